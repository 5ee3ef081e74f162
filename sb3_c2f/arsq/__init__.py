from sb3_c2f.arsq.arsq import ARSQ
from sb3_c2f.arsq.policies import ARSQPolicy, CnnPolicy, MlpPolicy, MultiInputPolicy

__all__ = ["ARSQ", "ARSQPolicy", "CnnPolicy", "MlpPolicy", "MultiInputPolicy"]
