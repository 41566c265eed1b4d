"""M-QD's direct model: genotype -> (fitness, descriptor), the authors'
DeterministicQDSurrogate (36 -> 64 ReLU -> 1 + D) with its trainer.

Trained on the current real archive (not every evaluation), warm-started, with
inputs and outputs standardised by the statistics of the data of each fit.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from daqd.hexapod.controller import N_PARAMS
from daqd.models.config import DirectConfig, config_from_state, config_state
from daqd.models.ensemble import MIN_STD
from daqd.models.training import EarlyStopping, load_optimizer_state, optimizer_state


def _stats(x: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    mean = x.mean(axis=0, dtype=np.float64)
    std = x.std(axis=0, dtype=np.float64)
    std[std < MIN_STD] = 1.0
    return torch.from_numpy(mean.astype(np.float32)), torch.from_numpy(std.astype(np.float32))


class DirectModel:
    def __init__(self, descriptor_dim: int, config: DirectConfig = DirectConfig(), seed: int = 0):
        self.config = config
        self.descriptor_dim = int(descriptor_dim)
        generator = torch.Generator().manual_seed(int(seed))
        self.net = torch.nn.Sequential(
            torch.nn.Linear(N_PARAMS, config.hidden), torch.nn.ReLU(), torch.nn.Linear(config.hidden, 1 + descriptor_dim)
        )
        for layer in (self.net[0], self.net[2]):
            torch.nn.init.xavier_uniform_(layer.weight, generator=generator)
            torch.nn.init.zeros_(layer.bias)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=config.lr)
        n_out = 1 + descriptor_dim
        self.normaliser = {
            "input_mean": torch.zeros(N_PARAMS),
            "input_std": torch.ones(N_PARAMS),
            "output_mean": torch.zeros(n_out),
            "output_std": torch.ones(n_out),
        }

    def _inputs(self, genotypes) -> torch.Tensor:
        g = torch.as_tensor(np.asarray(genotypes, np.float32))
        return (g - self.normaliser["input_mean"]) / self.normaliser["input_std"]

    def predict(self, genotypes) -> tuple[np.ndarray, np.ndarray]:
        """Descriptors (B, D) and fitness (B,)."""
        with torch.inference_mode():
            out = self.net(self._inputs(genotypes)) * self.normaliser["output_std"] + self.normaliser["output_mean"]
        out = out.numpy()
        return out[:, 1:].copy(), out[:, 0].copy()

    def fit(self, genotypes, descriptors, fitness, rng: np.random.Generator) -> dict:
        """Warm-started MSE fit with a holdout split and early stopping."""
        g = np.asarray(genotypes, np.float32)
        targets = np.concatenate([np.asarray(fitness, np.float32)[:, None], np.asarray(descriptors, np.float32)], 1)
        n = len(g)
        if n < 2:
            raise ValueError(f"the direct model needs at least 2 examples, got {n}")
        cfg = self.config
        self.normaliser["input_mean"], self.normaliser["input_std"] = _stats(g)
        self.normaliser["output_mean"], self.normaliser["output_std"] = _stats(targets)
        x = self._inputs(g)
        y = (torch.from_numpy(targets) - self.normaliser["output_mean"]) / self.normaliser["output_std"]
        perm = torch.from_numpy(rng.permutation(n))
        n_train = int((1.0 - cfg.holdout_fraction) * n)  # >= 1 for n >= 2, leaves >= 1 out
        x_train, y_train = x[perm[:n_train]], y[perm[:n_train]]
        x_test, y_test = x[perm[n_train:]], y[perm[n_train:]]

        stopping = EarlyStopping(cfg.patience, cfg.min_improvement)
        steps = 0
        while not stopping.stop and steps < cfg.max_steps:
            order = torch.from_numpy(rng.permutation(n_train))
            for lo in range(0, n_train, cfg.batch_size):
                if steps == cfg.max_steps:
                    break
                rows = order[lo : lo + cfg.batch_size]
                loss = F.mse_loss(self.net(x_train[rows]), y_train[rows])
                self.optimizer.zero_grad()
                loss.backward()
                self.optimizer.step()
                steps += 1
            with torch.no_grad():
                stopping.update(F.mse_loss(self.net(x_test), y_test).item())
        return {
            "epochs": len(stopping.history),
            "steps": steps,
            "holdout_loss_history": stopping.history,
            "holdout_loss": stopping.history[-1],
            "n_samples": n,
        }

    def state(self) -> dict:
        return {
            "config": config_state(self.config),
            "descriptor_dim": np.int64(self.descriptor_dim),
            "weights": {k: v.detach().numpy().copy() for k, v in self.net.state_dict().items()},
            "normaliser": {k: v.numpy().copy() for k, v in self.normaliser.items()},
            "optimizer": optimizer_state(self.optimizer),
        }

    @classmethod
    def from_state(cls, state: dict) -> "DirectModel":
        """The model a :meth:`state` holds (a model file's, for the model check)."""
        model = cls(int(state["descriptor_dim"]), config_from_state(DirectConfig, state["config"]))
        model.load_state(state)
        return model

    def load_state(self, state: dict) -> None:
        config = config_from_state(DirectConfig, state["config"])
        if config != self.config or int(state["descriptor_dim"]) != self.descriptor_dim:
            raise ValueError(
                f"direct model state is for {config} with D={int(state['descriptor_dim'])}, "
                f"this model is {self.config} with D={self.descriptor_dim}"
            )
        self.net.load_state_dict({k: torch.tensor(np.asarray(v)) for k, v in state["weights"].items()})
        self.normaliser = {k: torch.tensor(np.asarray(v, np.float32)) for k, v in state["normaliser"].items()}
        load_optimizer_state(self.optimizer, state["optimizer"])

    def architecture(self) -> dict:
        return {
            "type": "direct",
            "layer_sizes": [N_PARAMS, self.config.hidden, 1 + self.descriptor_dim],
            "activation": "relu",
            "outputs": "standardised [fitness, descriptor]",
            "parameters": int(sum(p.numel() for p in self.net.parameters())),
        }
