"""A custom SB3 features extractor in an importable module, for the fixture that checks
`zo import-sb3` refuses a features extractor it cannot reproduce (a Linear layer with its
own weights between the observation and the policy MLP)."""

import torch as th
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor


class LinearExtractor(BaseFeaturesExtractor):
    def __init__(self, observation_space, features_dim=16):
        super().__init__(observation_space, features_dim)
        self.linear = th.nn.Linear(observation_space.shape[0], features_dim)

    def forward(self, observations):
        return th.relu(self.linear(observations))
