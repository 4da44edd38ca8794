"""Simulated vision-language observer: the VLM stand-in of the benchmark and the SITL runs."""

from sim.observer.config import ObserverProfile, available_profiles, load_profile
from sim.observer.observer import SimulatedObserver

__all__ = ["ObserverProfile", "SimulatedObserver", "available_profiles", "load_profile"]
