"""Controllers, all with the SB3 ``predict`` / ``reset`` interface of :class:`Controller`."""

from underactuated2r.control.base import Controller, decode_observation

__all__ = ["Controller", "decode_observation"]
