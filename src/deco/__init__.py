"""DECO: a decoupled multimodal diffusion transformer policy with a plug-in tactile adapter."""

__version__ = "0.1.0"
