"""The paper's baselines in DECO's harness: Diffusion Policy (DP), DP.t and ACT.

`deco.baselines.config` holds their configs (no torch import; their presets are in deco.config);
`deco.baselines.policies` builds the policy of any config or checkpoint, DECO's included, so that the trainer, the
runtime, the server and the evaluation use one code path for every policy.
"""
