"""Controllers, all with the SB3 ``predict`` / ``reset`` interface of :class:`Controller`."""

from underactuated2r.control.base import Controller, decode_observation
from underactuated2r.control.expert import SteeringExpert
from underactuated2r.control.paper_scheme import PaperSchemeController

__all__ = ["Controller", "PaperSchemeController", "SteeringExpert", "decode_observation"]
