from sb3_c2f.cqn.cqn import CQN
from sb3_c2f.cqn.policies import CnnPolicy, CQNPolicy, MlpPolicy, MultiInputPolicy

__all__ = ["CQN", "CQNPolicy", "CnnPolicy", "MlpPolicy", "MultiInputPolicy"]
