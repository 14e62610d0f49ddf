"""The cloud controller: Pinocchio model, controllers, drift compensation and the cloud core."""
