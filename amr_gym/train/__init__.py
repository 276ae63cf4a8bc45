"""Training of learned policies for AMRTrack-v0 (needs the ``train`` extra:
stable-baselines3, torch, tensorboard, rich).

``python -m amr_gym.train.ppo --config amr_gym/train/configs/ppo.json`` trains one PPO seed;
``python -m amr_gym.train.seeds`` trains and scores several seeds on the test split.

May import: every layer below the CLI (:mod:`amr_gym.utils` included) except
:mod:`amr_gym.workflow` and :mod:`amr_gym.classroom`. The checkout's ``train/`` folder
holds entry points to these modules (``python -m train.ppo``).
"""
