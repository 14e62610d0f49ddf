"""The bundled cloud controllers, each a plugin (common/control/controller.py) selected by ``controller.name`` and
passive w.r.t. (-dq_c, tau_c).

This package is the project's ``tdpa_cloud.controllers`` entry point (pyproject.toml): importing it
imports every module in it, so adding a controller is adding one file that calls ``register`` once.
"""

from __future__ import annotations

import importlib
import pkgutil

from common.physics.pinocchio_model import PinocchioModel
from common.config.scenario import ControllerSection
from common.control.controller import Controller, controllers

for _module in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_module.name}")


def build_controller(cfg: ControllerSection, model: PinocchioModel, ts_s: float) -> Controller:
    """The controller ``cfg`` names (validated with its keys when the scenario loaded); ts_s [s] its sample time."""
    return controllers()[cfg.name].build(cfg.params, model, ts_s)
