"""Controllers, all ``underactuated2r.control.base.Policy`` objects through ``Controller``."""

from underactuated2r.control.base import Controller, Policy, decode_observation
from underactuated2r.control.expert import SteeringExpert
from underactuated2r.control.paper_scheme import PaperSchemeController

__all__ = ["Controller", "PaperSchemeController", "Policy", "SteeringExpert", "decode_observation"]
