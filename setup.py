"""Package layout (the rest of the metadata is in setup.cfg).

``zoo_configs/`` stays at the top of the repository, where rl-zoo3 users expect it, and is
installed as the package ``sb3_c2f.zoo_configs`` so that a non-editable install finds the configs
(:func:`sb3_c2f.zoo.config_dir`).
"""

from setuptools import find_packages, setup

setup(
    packages=[
        *find_packages(include=["sb3_c2f", "sb3_c2f.*", "c2f_envs", "c2f_envs.*", "c2f_episodes"]),
        "sb3_c2f.zoo_configs",
    ],
    package_dir={"sb3_c2f.zoo_configs": "zoo_configs"},
)
