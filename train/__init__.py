"""Training of learned policies for AMRTrack-v0 (needs the ``train`` extra:
stable-baselines3, torch, tensorboard, rich).

``python -m train.ppo --config train/configs/ppo.json`` trains one PPO seed;
``python -m train.seeds`` trains and scores several seeds on the test split.
"""
