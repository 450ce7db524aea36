"""Disturbance observers; any controller can be combined with any observer."""

from slidingmode.observers.ndob import NDOB, NoObserver

__all__ = ["NDOB", "NoObserver"]
