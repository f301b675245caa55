"""The root of the project's error hierarchy (``controller.exceptions`` extends it).

It lives in ``tasks``, the lowest package, so that every layer can raise it
without importing the layers above.
"""

from __future__ import annotations


class TeleopIKError(ValueError):
    """Base class of every error this project raises on purpose."""


class InvalidParameterError(TeleopIKError):
    """A controller or task parameter is out of its valid range."""
