"""A third-party plugin for the registry tests: found through a (faked) entry point."""

import numpy as np

from vprbench.api.method import MatchResult, Method
from vprbench.core.registry import register_method


@register_method
class ToyIdentity(Method):
    """Matches query i to reference i (a plugin that lives outside vprbench)."""

    name = "toy-identity"
    default_config = {"offset": 0}

    def preprocess(self):
        return None

    def extract(self, images, traverse, role):
        return len(traverse)

    def match(self, n_ref, n_query):
        scores = -np.abs(np.arange(n_ref)[None, :] - np.arange(n_query)[:, None] - self.config["offset"])
        return MatchResult.from_scores(scores.astype(np.float32))
