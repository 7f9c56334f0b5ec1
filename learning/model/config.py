"""Model and training configs (configs/model/*.yaml), frozen and validated; errors name the file and field."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

from cograsp.runtime.config.reader import Fields, load_yaml

MAP_ENCODERS = ("small_cnn", "resnet18")
OPTIMIZERS = ("adamw",)
NEGATIVE_MODES = ("uniform", "searched_first")  # how cograsp.learning.train.loss.pair_weights draws negatives
AUGMENTATIONS = ("none", "mirror_y")  # cograsp.learning.train.augment: each training situation as it is or mirrored


@dataclass(frozen=True)
class ModelConfig:
    embedding_size: int = 44
    hidden: int = 32
    set_features: int = 128
    map_features: int = 128
    map_encoder: str = "small_cnn"
    map_weights: str | None = None


@dataclass(frozen=True)
class TrainConfig:
    batch_size: int = 37
    epochs: int = 83
    alpha: float = 1.10
    tau: float = 6.15e-2
    optimizer: str = "adamw"
    learning_rate: float = 2.61e-4
    weight_decay: float = 1.0e-4
    scheduler_factor: float = 0.3741
    scheduler_patience: int = 3
    split_train: float = 0.7
    split_validation: float = 0.2
    split_test: float = 0.1
    seed: int = 0
    threads: int = 1
    negatives: str = "uniform"   # one of NEGATIVE_MODES
    augment: str = "none"        # one of AUGMENTATIONS


@dataclass(frozen=True)
class ExperimentConfig:
    name: str
    model: ModelConfig
    train: TrainConfig
    source: str | None = None

    def to_dict(self) -> dict:
        return {"name": self.name, "model": asdict(self.model), "train": asdict(self.train), "source": self.source}

    @classmethod
    def from_dict(cls, d: dict) -> ExperimentConfig:
        return cls(d["name"], ModelConfig(**d["model"]), TrainConfig(**d["train"]), d.get("source"))


#: the widest layer: the paper's are 32-128 wide; a width in the millions is no model a machine here trains
MAX_WIDTH = 4096
_WIDE = "layer width; the shipped models' are 32-128"
MAX_COUNT = 1_000_000   # batch size, epochs, patience: larger is a typing mistake, or a run that never ends
MAX_THREADS = 1024


def parse_experiment(data: dict, source: str | Path | None = None) -> ExperimentConfig:
    f = Fields(data, source)
    f.check_keys(["name", "model", "train"])
    m = f.mapping("model")
    m.check_keys([], ["embedding_size", "hidden", "set_features", "map_features", "map_encoder", "map_weights"])
    d = ModelConfig()
    encoder = m.string("map_encoder", d.map_encoder, choices=MAP_ENCODERS)
    weights = m.raw("map_weights", None)
    if weights is not None:
        if encoder != "resnet18":
            raise m.error(f"weights can only be loaded into resnet18 (map_encoder is {encoder!r})", "map_weights")
        weights = m.string("map_weights")
        path = Path(weights) if Path(weights).is_absolute() or source is None else Path(source).parent / weights
        if not path.is_file() and not Path(weights).is_file():
            raise m.error(f"file not found: {weights}", "map_weights")
        weights = str(path if path.is_file() else Path(weights))
    model = ModelConfig(
        embedding_size=m.integer("embedding_size", d.embedding_size, minimum=2, maximum=MAX_WIDTH, why=_WIDE),
        hidden=m.integer("hidden", d.hidden, minimum=4, maximum=MAX_WIDTH, why=_WIDE),
        set_features=m.integer("set_features", d.set_features, minimum=4, maximum=MAX_WIDTH, why=_WIDE),
        map_features=m.integer("map_features", d.map_features, minimum=4, maximum=MAX_WIDTH, why=_WIDE),
        map_encoder=encoder,
        map_weights=weights,
    )
    t = f.mapping("train")
    t.check_keys([], ["batch_size", "epochs", "alpha", "tau", "optimizer", "learning_rate", "weight_decay",
                      "scheduler", "split", "seed", "threads", "negatives", "augment"])
    dt = TrainConfig()
    alpha = t.number("alpha", dt.alpha, positive=True)
    if alpha < 1.0:
        raise t.error(f"must be at least 1 (K = alpha * max |DC| must hold every positive), got {alpha:g}", "alpha")
    sched = t.mapping("scheduler") if t.has("scheduler") else Fields({}, source, t.field("scheduler"))
    sched.check_keys([], ["factor", "patience"])
    factor = sched.number("factor", dt.scheduler_factor, positive=True)
    if factor >= 1.0:
        raise sched.error(f"must be below 1, got {factor:g}", "factor")
    split = t.mapping("split") if t.has("split") else Fields({}, source, t.field("split"))
    split.check_keys([], ["train", "validation", "test"])
    fr = [split.number(k, v, nonnegative=True) for k, v in
          (("train", dt.split_train), ("validation", dt.split_validation), ("test", dt.split_test))]
    if abs(sum(fr) - 1.0) > 1e-6 or fr[0] <= 0 or fr[1] <= 0:
        raise split.error(f"fractions must be positive for train and validation and sum to 1, got {fr}")
    train = TrainConfig(
        batch_size=t.integer("batch_size", dt.batch_size, minimum=1, maximum=MAX_COUNT, why="situations per step"),
        epochs=t.integer("epochs", dt.epochs, minimum=1, maximum=MAX_COUNT, why="passes over the data"),
        alpha=alpha,
        tau=t.number("tau", dt.tau, positive=True),
        optimizer=t.string("optimizer", dt.optimizer, choices=OPTIMIZERS),
        learning_rate=t.number("learning_rate", dt.learning_rate, positive=True),
        weight_decay=t.number("weight_decay", dt.weight_decay, nonnegative=True),
        scheduler_factor=factor,
        scheduler_patience=sched.integer("patience", dt.scheduler_patience, minimum=0, maximum=MAX_COUNT,
                                         why="epochs"),
        split_train=fr[0], split_validation=fr[1], split_test=fr[2],
        seed=t.integer("seed", dt.seed, minimum=0, maximum=2**63 - 1, why="a non-negative 64-bit integer"),
        threads=t.integer("threads", dt.threads, minimum=1, maximum=MAX_THREADS, why="torch CPU threads"),
        negatives=t.string("negatives", dt.negatives, choices=NEGATIVE_MODES),
        augment=t.string("augment", dt.augment, choices=AUGMENTATIONS),
    )
    return ExperimentConfig(f.string("name"), model, train, str(source) if source else None)


def load_experiment(path: str | Path) -> ExperimentConfig:
    return parse_experiment(load_yaml(path), path)
