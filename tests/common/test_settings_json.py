"""The plain JSON values a run, an offline run and a study record of their settings."""

import json
from enum import Enum

import numpy as np
import torch as th
from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit

from sb3_vlog.common.settings import to_json_value
from sb3_vlog.common.torch_layers import MahjongCNN


class Colour(Enum):
    RED = "red"


def schedule(progress: float) -> float:
    return progress


def test_every_kind_of_setting_becomes_json_that_round_trips() -> None:
    settings = {
        "train_freq": TrainFreq(4, TrainFrequencyUnit.STEP),
        "colour": Colour.RED,
        "net_arch": (64, 64),
        "gamma": np.float32(0.5),
        "steps": np.int64(3),
        "activation_fn": th.nn.ReLU,
        "learning_rate": schedule,
        1: None,
        "device": th.device("cpu"),
    }
    out = to_json_value(settings)
    assert out == {
        "train_freq": {"frequency": 4, "unit": "step"},
        "colour": "red",
        "net_arch": [64, 64],
        "gamma": 0.5,
        "steps": 3,
        "activation_fn": "ReLU",
        "learning_rate": "schedule",
        "1": None,
        "device": "device(type='cpu')",
    }
    assert type(out["steps"]) is int and type(out["gamma"]) is float
    assert json.loads(json.dumps(out)) == out


def test_qualified_class_names_are_what_the_model_loader_imports() -> None:
    named = to_json_value({"features_extractor_class": MahjongCNN}, qualified_types=True)
    assert named == {"features_extractor_class": "sb3_vlog.common.torch_layers:MahjongCNN"}
    module, _, name = named["features_extractor_class"].partition(":")
    assert getattr(__import__(module, fromlist=[name]), name) is MahjongCNN
