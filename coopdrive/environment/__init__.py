"""The gym's environments: the multi-agent PettingZoo env and its single-ego Gymnasium view."""
