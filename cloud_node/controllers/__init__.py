"""Cloud controllers, selected by ``controller.name``. Each is passive w.r.t. (-dq_c, tau_c)."""

from __future__ import annotations

from cloud_node.controllers.cartesian_impedance import CartesianImpedance
from cloud_node.controllers.cartesian_pd import CartesianPD
from cloud_node.model import PinocchioModel
from common.config import ControllerSection

REGISTRY = {"cartesian_pd": CartesianPD, "cartesian_impedance": CartesianImpedance}


def build_controller(cfg: ControllerSection, model: PinocchioModel, ts_s: float) -> CartesianPD | CartesianImpedance:
    """The controller named in ``cfg`` (its name is validated by the config); ts_s [s] its sample time."""
    return REGISTRY[cfg.name].from_config(cfg, model, ts_s)
