"""The obedient multi-armed bandit (SPEC C, thesis ch. 3): operating-mode selection.

- :mod:`stages.bandit.params`: ``BanditParams``, the ``bandit`` section of params.yaml;
- :mod:`stages.bandit.environments`: cost environments (mobility scenarios, excavation
  substrate) with nominal costs, off-nominal costs and an exteroceptive signal;
- :mod:`stages.bandit.policies`: epsilon-greedy OMAB, UCB1 OMAB, PIU and PIU-ED,
  vectorised over runs, and their rollout;
- :mod:`stages.bandit.metrics`: disappointment and the figures summarised from it;
- :mod:`stages.bandit.stage`: stage ``bandit`` (importing it registers the stage).
"""
