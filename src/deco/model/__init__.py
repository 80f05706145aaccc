"""The DECO network: a plain nn.Module tree (see deco.model.deco for the shape legend)."""

from deco.model.deco import DECO, Context, count_parameters, is_plugin_parameter, mark_trainable

__all__ = ["DECO", "Context", "count_parameters", "is_plugin_parameter", "mark_trainable"]
