"""Probabilistic ensemble dynamics model: (s, a) -> Gaussian over the state change.

All E members live in one tensor per layer, W of shape (E, in, out), so a forward
pass over every member is one ``baddbmm`` per layer (as in the authors'
``ParallelizedLayer``). The network sees standardised inputs (s, a) and predicts
mean and log-std of the standardised Δs; the normaliser statistics are buffers
refitted by :func:`daqd.models.training.train` on the whole replay buffer. What the
inputs and outputs are (the recorded state and its change, or the heading-frame state
and pose change) is the config's ``state`` (:mod:`daqd.models.frames`).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from daqd.models.config import EnsembleConfig, config_from_state, config_state
from daqd.models.frames import representation
from daqd.trajectory import ACTION_DIM, STATE_DIM

#: inputs of the authors' model (state and action)
IN_DIM = STATE_DIM + ACTION_DIM
# the authors' fit_input_stats: near-constant columns are left unscaled
MIN_STD = 1e-12


def _init_weight(members: int, n_in: int, n_out: int, generator: torch.Generator) -> torch.Tensor:
    # the authors' truncated-normal-like init: fmod(N(0,1), 2) / (2 sqrt(in))
    w = torch.randn(members, n_in, n_out, generator=generator)
    return torch.fmod(w, 2.0) / (2.0 * np.sqrt(n_in))


class ProbabilisticEnsemble(torch.nn.Module):
    """DA-QD's dynamics model, every member in one batched network.

    Args:
        config: Members, layers, log-std bounds and the state representation.
        seed: Seeds the initial weights alone (a ``daqd.rng.torch_seed``), so that
            they do not depend on torch's global generator.
    """

    def __init__(self, config: EnsembleConfig = EnsembleConfig(), seed: int = 0):
        super().__init__()
        self.config = config
        generator = torch.Generator().manual_seed(int(seed))
        self.representation = representation(config.state, config.step)
        self.in_dim, self.out_dim = self.representation.in_dim, self.representation.out_dim
        sizes = (self.in_dim, *config.hidden, 2 * self.out_dim)
        E = config.members
        self.weights = torch.nn.ParameterList(
            [torch.nn.Parameter(_init_weight(E, i, o, generator)) for i, o in zip(sizes[:-1], sizes[1:])]
        )
        # (E, 1, out) so baddbmm broadcasts the bias over the batch
        self.biases = torch.nn.ParameterList([torch.nn.Parameter(torch.zeros(E, 1, o)) for o in sizes[1:]])
        self.register_buffer("input_mean", torch.zeros(self.in_dim))
        self.register_buffer("input_std", torch.ones(self.in_dim))
        self.register_buffer("target_mean", torch.zeros(self.out_dim))
        self.register_buffer("target_std", torch.ones(self.out_dim))

    @property
    def members(self) -> int:
        return self.config.members

    def layers(self) -> list[tuple[torch.nn.Parameter, torch.nn.Parameter]]:
        return list(zip(self.weights, self.biases))

    # --- normaliser -----------------------------------------------------

    def fit_normaliser(self, inputs: np.ndarray, targets: np.ndarray) -> None:
        """Refit the standardisation statistics on all the data (float64 sums,
        stored float32); near-constant columns keep a standard deviation of 1.

        Args:
            inputs: ``(N, in_dim)`` model inputs in physical units.
            targets: ``(N, out_dim)`` targets in physical units.
        """

        def stats(x):
            mean = x.mean(axis=0, dtype=np.float64)
            std = x.std(axis=0, dtype=np.float64)
            std[std < MIN_STD] = 1.0
            return torch.from_numpy(mean.astype(np.float32)), torch.from_numpy(std.astype(np.float32))

        mean, std = stats(inputs)
        self.input_mean.copy_(mean)
        self.input_std.copy_(std)
        mean, std = stats(targets)
        self.target_mean.copy_(mean)
        self.target_std.copy_(std)

    def refit_normaliser_preserving(self, inputs: np.ndarray, targets: np.ndarray) -> None:
        """``fit_normaliser``, then the first and last layers rescaled so that the model
        computes the same function in physical units as before the refit: the mean
        exactly (up to float32), the log-std up to its soft bounds, which act after the
        shift. A model never fitted (the initial statistics) is only refitted: its
        function is the random initialisation's, nothing worth keeping."""
        old = [getattr(self, n).clone() for n in ("input_mean", "input_std", "target_mean", "target_std")]
        self.fit_normaliser(inputs, targets)
        mu0, s0, nu0, t0 = old
        if bool(torch.all(mu0 == 0)) and bool(torch.all(s0 == 1)) and bool(torch.all(t0 == 1)):
            return
        with torch.no_grad():
            # old standardised input = new one * scale + shift: fold both into layer 0
            scale, shift = self.input_std / s0, (self.input_mean - mu0) / s0
            w, b = self.weights[0], self.biases[0]
            b += torch.matmul(shift, w).unsqueeze(1)
            w *= scale[None, :, None]
            # new standardised mean = old * r + c, and log-std + log r: fold into the last layer
            r = t0 / self.target_std
            c = (nu0 - self.target_mean) / self.target_std
            w, b, o = self.weights[-1], self.biases[-1], self.out_dim
            w[..., :o] *= r
            b[..., :o] = b[..., :o] * r + c
            b[..., o:] += torch.log(r)

    def reinitialise(self, generator: torch.Generator) -> None:
        """Fresh weights (the initialisation's distribution) and zero biases."""
        with torch.no_grad():
            for w, b in self.layers():
                w.copy_(_init_weight(*w.shape, generator))
                b.zero_()

    def normalise_inputs(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.input_mean) / self.input_std

    def normalise_targets(self, delta: torch.Tensor) -> torch.Tensor:
        return (delta - self.target_mean) / self.target_std

    # --- forward --------------------------------------------------------

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Predict the Gaussian of each member.

        Args:
            x: Standardised inputs ``(E, B, in_dim)``.

        Returns:
            Mean and log-std ``(E, B, out_dim)`` of the standardised targets (Δs for
            the authors' state), the log-std softly bounded by the config.
        """
        h = x
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(self.layers()):
            h = torch.baddbmm(b, h, w)
            if i < last:
                h = F.relu(h)
        mean, logstd = h[..., :self.out_dim], h[..., self.out_dim:]
        hi, lo = self.config.logstd_max, self.config.logstd_min
        logstd = hi - F.softplus(hi - logstd)
        logstd = lo + F.softplus(logstd - lo)
        return mean, logstd

    def _inputs(self, s, a) -> torch.Tensor:
        s = torch.as_tensor(s, dtype=torch.float32)
        a = torch.as_tensor(a, dtype=torch.float32)
        E = self.members
        if s.ndim == 2:
            s = s.expand(E, *s.shape)
        if a.ndim == 2:
            a = a.expand(E, *a.shape)
        if s.shape[0] != E or a.shape[:2] != s.shape[:2]:
            raise ValueError(f"states {tuple(s.shape)} and actions {tuple(a.shape)} do not fit {E} members")
        return torch.cat([s, a], dim=-1)

    def predict_delta(self, s, a) -> torch.Tensor:
        """Each member's mean target in physical units.

        Args:
            s: Inputs' state part ``(B, S)`` (shared by every member) or ``(E, B, S)``;
                ``S`` is 48 for the authors' state.
            a: Actions ``(B, 18)`` or ``(E, B, 18)``.

        Returns:
            ``(E, B, out_dim)``: Δs (48) for the authors' state.

        Raises:
            ValueError: The shapes do not fit each other or the number of members.
        """
        mean, _ = self(self.normalise_inputs(self._inputs(s, a)))
        return mean * self.target_std + self.target_mean

    def step(self, s, a) -> torch.Tensor:
        """One step of every member's own mean, no sampling.

        Args:
            s: States ``(B, 48)`` or ``(E, B, 48)``.
            a: Actions ``(B, 18)`` or ``(E, B, 18)``.

        Returns:
            Next states ``(E, B, 48)``.

        Raises:
            ValueError: The model's state is not the authors' (a heading-frame model
                is rolled out by :func:`daqd.models.imagination.imagine`, which
                integrates the pose), or the shapes do not fit.
        """
        if self.config.state != "authors":
            raise ValueError(f"step() takes the recorded state; this model's state is {self.config.state!r}")
        s = torch.as_tensor(s, dtype=torch.float32)
        return s + self.predict_delta(s, a)

    # --- state ----------------------------------------------------------

    def state(self) -> dict:
        """Everything needed to rebuild the model, as numpy arrays."""
        return {
            "config": config_state(self.config),
            "weights": {f"layer{i}": w.detach().numpy().copy() for i, w in enumerate(self.weights)},
            "biases": {f"layer{i}": b.detach().numpy().copy() for i, b in enumerate(self.biases)},
            "normaliser": {
                name: getattr(self, name).numpy().copy()
                for name in ("input_mean", "input_std", "target_mean", "target_std")
            },
        }

    def load_state(self, state: dict) -> None:
        """Take the weights and normaliser of :meth:`state` (a model file's ``/model``).

        Raises:
            ValueError: ``state`` is for another config (layers, members, state...).
            ConfigError: ``state``'s config is not a valid :class:`EnsembleConfig`.
        """
        config = config_from_state(EnsembleConfig, state["config"])
        if config != self.config:
            raise ValueError(f"model state is for {config}, this model is {self.config}")
        with torch.no_grad():
            for i, (w, b) in enumerate(self.layers()):
                w.copy_(torch.from_numpy(np.asarray(state["weights"][f"layer{i}"], dtype=np.float32)))
                b.copy_(torch.from_numpy(np.asarray(state["biases"][f"layer{i}"], dtype=np.float32)))
            for name, value in state["normaliser"].items():
                getattr(self, name).copy_(torch.from_numpy(np.asarray(value, dtype=np.float32)))

    @classmethod
    def from_state(cls, state: dict) -> "ProbabilisticEnsemble":
        """A model rebuilt from :meth:`state`, config included.

        Raises:
            ConfigError: ``state``'s config is not a valid :class:`EnsembleConfig`.
        """
        model = cls(config_from_state(EnsembleConfig, state["config"]))
        model.load_state(state)
        return model

    def architecture(self) -> dict:
        """A JSON-able description of the network (for the model file and inspect)."""
        sizes = [self.in_dim, *self.config.hidden, 2 * self.out_dim]
        actions = "18" if self.config.step == 1 else f"18 x {self.config.step} control steps"
        return {
            "type": "probabilistic_ensemble",
            "members": self.members,
            "layer_sizes": sizes,
            "activation": "relu",
            "state": self.config.state,
            "step": self.config.step,
            "inputs": (f"standardised (s 48, a {actions})" if self.config.state == "authors"
                       else f"standardised (heading-frame features 46, a {actions})"),
            "outputs": (f"mean and log-std of standardised delta s ({self.out_dim} + {self.out_dim})"
                        if self.config.state == "authors" else
                        f"mean and log-std of the standardised feature change and heading-frame pose change "
                        f"({self.out_dim} + {self.out_dim})"),
            "logstd_bounds": [self.config.logstd_min, self.config.logstd_max],
            "weight_decay": list(self.config.weight_decay),
            "parameters": int(sum(p.numel() for p in self.parameters())),
        }
