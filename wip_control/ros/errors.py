"""Errors of the ROS side: a rejected input and a node that cannot start."""

from __future__ import annotations


class InputError(ValueError):
    """A received message that the stack rejects; the message says why."""



class StartupError(RuntimeError):
    """A node cannot start (bad parameter, ...); the message names the cause."""
