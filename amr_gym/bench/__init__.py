"""The benchmark: scores, the evaluation loop, the protocol (tracks, seeds, conditions)
and the leaderboard.

- :mod:`~amr_gym.bench.scoring`: tracking error, lap completion, effort, bootstrap CIs;
- :mod:`~amr_gym.bench.evaluation`: one loop for every entry;
- :mod:`~amr_gym.bench.protocol`: the train / validation / test split;
- :mod:`~amr_gym.bench.protocols`: every protocol version as data (v1, v2, v3:
  :data:`~amr_gym.bench.protocols.PROTOCOLS`);
- :mod:`~amr_gym.bench.runner` and :mod:`~amr_gym.bench.report`: the one runner and the
  one report of every protocol (a layout per version, as data: sections, figures,
  columns; its statistics, sections, figures, v1's table and the rliable report of a set
  of episodes are its modules);
- :mod:`~amr_gym.bench.isolation`: a user's entry in a process of its own, with a timeout;
- :mod:`~amr_gym.bench.leaderboard`: protocol v1's ``run`` and names (one entry on a set
  of episodes, v1's table); :mod:`~amr_gym.bench.leaderboard_v2`: v2's (deprecated);
- :mod:`~amr_gym.bench.stats`: rliable's statistics over tracks and runs (score matrices,
  normalisation, stratified bootstrap, probability of improvement, power); their report:
  :mod:`~amr_gym.bench.report.statistics` (``summarise``).

May import: :mod:`amr_gym.paper`, :mod:`amr_gym.world`, :mod:`amr_gym.plants`,
:mod:`amr_gym.envs`, :mod:`amr_gym.baselines`, :mod:`amr_gym.utils`.
"""
