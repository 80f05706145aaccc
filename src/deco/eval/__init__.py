"""Evaluation: closed-loop rollouts in DECO-Sim (`rollout`), reports (`report`) and rollout videos (`video`).

Importing `deco.eval` is cheap; import the submodules for the functions.
"""
