"""A HuMoR-style time-reversed conditional VAE over the 336-number pose state.

    config.py         frozen model and training configs
    frames.py         per-step canonical frames, states rebuilt from rotations + root (FK)
    model.py          prior p(z | x_t), encoder q(z | x_t, x_{t-1}), decoder, losses
    data.py           CMU clips played backwards -> training windows, contact labels
    rollout.py        the autoregressive loop (training with scheduled sampling, sampling)
    training.py       the training run and its command line
    reverse_model.py  ``HumorReverseModel``: the ``ReverseMotionModel`` interface
    weights.py        saving / loading (hash-checked, config JSON beside the weights)
"""
