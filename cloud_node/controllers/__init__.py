"""Cloud controllers, selected by ``controller.name``. Each is passive w.r.t. (-dq_c, tau_c)."""

from __future__ import annotations

from cloud_node.controllers.cartesian_pd import CartesianPD
from cloud_node.model import PinocchioModel
from common.config import ControllerSection

REGISTRY = {"cartesian_pd": CartesianPD}


def build_controller(cfg: ControllerSection, model: PinocchioModel) -> CartesianPD:
    """The controller named in ``cfg`` (its name is validated by the config)."""
    return REGISTRY[cfg.name].from_config(cfg, model)
