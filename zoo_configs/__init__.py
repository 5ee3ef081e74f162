"""rl-zoo3 hyperparameter files (``<algo>.yml``), installed as the package data ``sb3_c2f.zoo_configs``.

This folder stays at the top of the repository; setup.py maps it to ``sb3_c2f.zoo_configs``.
Find it with :func:`sb3_c2f.zoo.config_dir`.
"""
