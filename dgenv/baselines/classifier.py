"""Disturbance classifier of the local control agents (dissertation sections 3.5 D, 4.4.1 B,
Table 4.7, Appendix E).

A :class:`FaultClassifier` maps one DG's terminal-voltage window (80 samples over the first
50 ms after the fault onset, :func:`dgenv.baselines.classifier_data.voltage_window`; a model
knows the window method it was trained on and :meth:`FaultClassifier.window` applies it) to the
faulted line, one of the 22 classes of Appendix E, or to "unrecognised" (None). Each local
agent has its own classifier, trained on its own terminal voltage. Two architectures:

``arch="table-4.7"`` is the dissertation's network: ``newff(minmax(P), [200 300 200 22],
{'logsig' x4}, 'traingd')``: three hidden layers of 200, 300 and 200 logistic units and 22
logistic outputs, one per line, targets ``eye(22)``; weights by the Nguyen-Widrow rule over the
training inputs' ranges (MATLAB's ``initnw``, the default of ``newff``), then ``LW{2,1}`` and
``b{2}`` times 0.01 as in Appendix E; full-batch gradient descent (``traingd``, learning rate
0.01, MATLAB's default) on the sum-squared error (``sse``) until SSE <= 0.1 (goal), the gradient
norm < 1e-10, or 100000 epochs. An output above 0.8 names its line (the largest, if several);
otherwise the disturbance is unrecognised. It has no fault-type output (Table 4.7 has 22).

``arch="modern"`` (the default): two feature vectors per window, the samples (level) and the
samples minus the first (shape: the decay after the onset, a few hundredths of a pu), each
standardised per sample with the training mean and std (:func:`features`); a GELU MLP
(256-256-128) with two softmax heads, the line (22) and the PST fault type (codes 0-3, which
the controller database is keyed by as well); cross-entropy on both; Adam with decoupled
weight decay and cosine learning-rate decay, mini-batches; early stopping on a validation split
that holds out whole operating variations (load, fault duration within the window,
resistance); then temperature scaling of each head on that split (Guo et al. 2017, "On
calibration of modern neural networks", ICML). A calibrated line probability above
``threshold`` (0.8 by default, the dissertation's level) names the line.

Files: ``<stem>.pt`` holds ``state_dict()`` only (``torch.save``), read back with
``torch.load(..., weights_only=True)`` and nothing else; ``<stem>.json`` holds the
architecture, classes, case, DG, normalisation, calibration, threshold, training record and a
schema version. Both are written atomically. :func:`build_reference` generates the data,
trains both architectures for every DG of a case, evaluates them and writes a report;
:func:`add_cli` registers ``dgenv classifier build|eval``. See docs/classifier.md.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from ..cases.profiles import classifier_file
from ..sidecar import read_sidecar
from .classifier_data import (
    FAULT_CODES,
    FEEDER_CASES,
    WINDOW_METHODS,
    WINDOW_S,
    WINDOW_SAMPLES,
    Dataset,
    _atomic_write,
    generate_dataset,
    load_dataset,
    table_b1_lines,
    voltage_window,
)

FORMAT = "dgenv-fault-classifier"
SCHEMA_VERSION = 1
ARCHS = ("table-4.7", "modern")
FAITHFUL_HIDDEN = (200, 300, 200)        # Table 4.7
MODERN_HIDDEN = (256, 256, 128)
THRESHOLD = 0.8                          # Appendix E: find(out > 0.8)
TEMPERATURE_RANGE = (0.25, 10.0)         # bounds of the calibration search (see _fit_temperature)
LOGSIG_ACTIVE = (-4.0, 4.0)              # MATLAB logsig.m 'active' input range, used by initnw
FAITHFUL_DEFAULTS = {"epochs": 100000, "lr": 0.01, "goal": 0.1, "min_grad": 1e-10, "momentum": 0.0}
MODERN_DEFAULTS = {"epochs": 200, "batch_size": 256, "lr": 3e-3, "weight_decay": 1e-4, "patience": 40,
                   "val_fraction": 0.15, "noise_std": 0.0}
DATA_DIR = Path(__file__).resolve().parent.parent / "data"


class FaultPrediction(NamedTuple):
    """One classification: ``line`` ``(a, b)`` or None (unrecognised), its ``confidence``
    (faithful: the largest sigmoid output; modern: the calibrated probability), the PST
    ``code`` (None for the faithful net) and its probability ``code_confidence``."""

    line: tuple
    confidence: float
    code: int
    code_confidence: float


def _as_lines(classes) -> list:
    try:
        out = [(int(a), int(b)) for a, b in classes]
    except (TypeError, ValueError):
        raise ValueError(f"classes: need (a, b) bus pairs, got {classes!r}") from None
    if not out or len(set(out)) != len(out):
        raise ValueError(f"classes: need distinct (a, b) pairs, got {out!r}")
    return out


def _mlp(sizes, act) -> nn.Sequential:
    layers = []
    for i in range(len(sizes) - 1):
        layers += [nn.Linear(sizes[i], sizes[i + 1]), act()]
    return nn.Sequential(*layers)


class FaultClassifier(nn.Module):
    """Classifier of one DG's voltage window into a faulted line (and, modern, a fault type).

    ``arch``: ``"table-4.7"`` or ``"modern"``; ``classes``: the lines ``(a, b)`` in output
    order; ``case``, ``gen``: where it applies; ``n_samples``: window length (80);
    ``norm_mean``, ``norm_std`` (modern, pu, shape (2 n_samples,)): standardisation of the
    level and shape features (:func:`features`);
    ``temperature`` and ``code_temperature`` (modern): calibration of the two heads;
    ``threshold``: the confidence above which a line is named; ``window_method``: how its
    training windows were sampled (:func:`~dgenv.baselines.classifier_data.voltage_window`;
    :meth:`window` applies it); ``training``: JSON-safe record of how it was trained (kept in
    the sidecar).
    """

    def __init__(self, arch: str = "modern", classes=None, *, case: str, gen: str, codes=FAULT_CODES,
                 n_samples: int = WINDOW_SAMPLES, hidden=None, norm_mean=None, norm_std=None,
                 temperature: float = 1.0, code_temperature: float = 1.0, threshold: float = THRESHOLD,
                 window_method: str = "hold", training: dict = None):
        super().__init__()
        if window_method not in WINDOW_METHODS:
            raise ValueError(f"window_method: must be one of {WINDOW_METHODS}, got {window_method!r}")
        self.window_method = window_method
        if arch not in ARCHS:
            raise ValueError(f"arch: must be one of {ARCHS}, got {arch!r}")
        if classes is None:
            raise ValueError("classes: required (the lines (a, b) in output order)")
        self.arch = arch
        self.classes = _as_lines(classes)
        self.case, self.gen = str(case), str(gen)
        self.codes = tuple(codes)
        if not self.codes or len(set(self.codes)) != len(self.codes) or \
                any(isinstance(c, bool) or c not in FAULT_CODES for c in self.codes):
            raise ValueError(f"codes: need distinct PST fault codes from {FAULT_CODES}, got {codes!r}")
        self.codes = tuple(int(c) for c in self.codes)
        if isinstance(n_samples, bool) or not isinstance(n_samples, int) or n_samples < 2:
            raise ValueError(f"n_samples: must be an integer >= 2, got {n_samples!r}")
        self.n_samples = n_samples
        self.hidden = tuple(int(h) for h in (hidden or (FAITHFUL_HIDDEN if arch == "table-4.7" else MODERN_HIDDEN)))
        if isinstance(threshold, bool) or not isinstance(threshold, (int, float)) or not 0.0 < threshold < 1.0:
            raise ValueError(f"threshold: must be in (0, 1), got {threshold!r}")
        self.threshold = float(threshold)
        self.temperature, self.code_temperature = float(temperature), float(code_temperature)
        if self.temperature <= 0 or self.code_temperature <= 0:
            raise ValueError("temperature: must be > 0")
        self.training_record = dict(training or {})
        k = len(self.classes)
        if arch == "table-4.7":
            self.body = _mlp((n_samples,) + self.hidden + (k,), nn.Sigmoid)
            self.code_head = None
            self.norm_mean = self.norm_std = None
        else:
            self.body = _mlp((2 * n_samples,) + self.hidden, nn.GELU)
            self.line_head = nn.Linear(self.hidden[-1], k)
            self.code_head = nn.Linear(self.hidden[-1], len(self.codes))
            nf = 2 * n_samples
            self.norm_mean = np.zeros(nf) if norm_mean is None else np.asarray(norm_mean, dtype=float)
            self.norm_std = np.ones(nf) if norm_std is None else np.asarray(norm_std, dtype=float)
            if self.norm_mean.shape != (nf,) or self.norm_std.shape != (nf,) \
                    or not np.all(self.norm_std > 0) or not np.all(np.isfinite(self.norm_mean)):
                raise ValueError(f"norm_mean, norm_std: need finite shape ({nf},) (level and shape features), std > 0")

    # ---------------- forward ----------------
    def forward(self, x: torch.Tensor):
        """``(line_out, code_out)``: faithful: 22 sigmoid outputs and None; modern: the two
        heads' logits. ``x``: (N, n_samples) raw windows (pu)."""
        if self.arch == "table-4.7":
            return self.body(x), None
        f = features(x)
        z = (f - torch.as_tensor(self.norm_mean, dtype=x.dtype)) / torch.as_tensor(self.norm_std, dtype=x.dtype)
        h = self.body(z)
        return self.line_head(h), self.code_head(h)

    def _check_windows(self, v, name="v_window", single=False) -> np.ndarray:
        try:
            arr = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name}: need numbers (pu), got {type(v).__name__}") from None
        if single and arr.ndim != 1:
            raise ValueError(f"{name}: need one window of shape ({self.n_samples},), got shape {arr.shape}")
        arr = arr[None] if arr.ndim == 1 else arr
        if arr.ndim != 2 or arr.shape[1] != self.n_samples:
            raise ValueError(f"{name}: need {self.n_samples} samples (shape ({self.n_samples},) or "
                             f"(N, {self.n_samples})), got shape {np.shape(v)}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}: samples must be finite")
        return arr

    def scores(self, windows) -> tuple:
        """``(line_scores (N, K), code_probs (N, C) or None)``: faithful: the sigmoid outputs;
        modern: the calibrated softmax probabilities."""
        x = torch.as_tensor(self._check_windows(windows, "windows"), dtype=torch.float32)
        with torch.no_grad():
            out, code = self.eval()(x)
            if self.arch == "table-4.7":
                return out.numpy().astype(float), None
            return (torch.softmax(out / self.temperature, dim=1).numpy().astype(float),
                    torch.softmax(code / self.code_temperature, dim=1).numpy().astype(float))

    def predict_batch(self, windows) -> dict:
        """Classify many windows (N, n_samples): ``index`` (N,) into ``classes`` or -1
        (unrecognised), ``confidence``, ``raw_index`` (argmax, no threshold), ``code`` (PST code
        or -1) and ``code_confidence``."""
        s, c = self.scores(windows)
        raw = s.argmax(axis=1)
        conf = s.max(axis=1)
        out = {"index": np.where(conf > self.threshold, raw, -1), "confidence": conf, "raw_index": raw}
        if c is None:
            out["code"] = np.full(len(s), -1)
            out["code_confidence"] = np.full(len(s), np.nan)
        else:
            out["code"] = np.asarray(self.codes)[c.argmax(axis=1)]
            out["code_confidence"] = c.max(axis=1)
        return out

    def window(self, t, v, t_on: float) -> np.ndarray:
        """This model's input from a record: ``voltage_window(t, v, t_on)`` with the window
        method it was trained on (``t`` s, ``v`` pu, shape (..., T); ``t_on`` a record time)."""
        return voltage_window(t, v, t_on, self.n_samples, WINDOW_S, method=self.window_method)

    def predict_fault(self, v_window) -> FaultPrediction:
        """Classify one window of ``n_samples`` terminal-voltage samples (pu)."""
        p = self.predict_batch(self._check_windows(v_window, single=True))
        i = int(p["index"][0])
        code = int(p["code"][0])
        return FaultPrediction(self.classes[i] if i >= 0 else None, float(p["confidence"][0]),
                               code if code >= 0 else None, float(p["code_confidence"][0]))

    def predict(self, v_window) -> tuple:
        """``(line or None, confidence)`` for one window: the line ``(a, b)`` when the
        confidence exceeds ``threshold``, else None (unrecognised)."""
        p = self.predict_fault(v_window)
        return p.line, p.confidence

    # ---------------- files ----------------
    def meta(self) -> dict:
        """The JSON sidecar's content."""
        out = {"format": FORMAT, "schema_version": SCHEMA_VERSION, "arch": self.arch, "case": self.case,
               "gen": self.gen, "classes": [list(c) for c in self.classes], "codes": list(self.codes),
               "n_samples": self.n_samples, "window_s": WINDOW_S, "window": self.window_method,
               "hidden": list(self.hidden),
               "threshold": self.threshold, "training": self.training_record}
        if self.arch == "modern":
            out.update(norm_mean=self.norm_mean.tolist(), norm_std=self.norm_std.tolist(),
                       temperature=self.temperature, code_temperature=self.code_temperature)
        return out

    def save(self, path) -> Path:
        """Write ``<stem>.pt`` (state_dict only) and ``<stem>.json``; returns the .pt path."""
        pt, side = _model_paths(path)
        pt.parent.mkdir(parents=True, exist_ok=True)
        state = {k: v.detach().cpu().clone() for k, v in self.state_dict().items()}
        _atomic_write(pt, lambda fh: torch.save(state, fh), binary=True)
        _atomic_write(side, lambda fh: json.dump(self.meta(), fh, indent=1), binary=False)
        return pt


def features(x):
    """Modern input features of windows ``x`` (N, S), pu: the samples (level) and the samples
    minus the first one (shape, the decay after the onset), (N, 2S). Both are standardised
    separately, so that the shape, a few hundredths of a pu, is not drowned by the level."""
    if isinstance(x, torch.Tensor):
        return torch.cat([x, x - x[:, :1]], dim=1)
    x = np.asarray(x, dtype=float)
    return np.concatenate([x, x - x[:, :1]], axis=1)


def _model_paths(path):
    p = Path(path)
    if p.suffix in (".pt", ".json"):
        p = p.with_suffix("")
    return p.with_name(p.name + ".pt"), p.with_name(p.name + ".json")


def load_classifier(path) -> FaultClassifier:
    """Read a classifier written by :meth:`FaultClassifier.save`.

    The weights are read with ``torch.load(path, weights_only=True)`` (no other unpickling) and
    must be exactly the tensors the sidecar's architecture needs. Raises ValueError naming the
    bad field or file.
    """
    if Path(path).suffix == ".npz":
        raise ValueError(f"path: {path} is a dataset (.npz), not a classifier (a .pt with its .json sidecar)")
    pt, side = _model_paths(path)
    for p in (pt, side):
        if not p.is_file():
            raise ValueError(f"path: {p} does not exist (a classifier is a .pt with its .json sidecar)")
    meta = read_sidecar(side, FORMAT, SCHEMA_VERSION)
    for key in ("arch", "case", "gen", "classes", "codes", "n_samples", "hidden", "threshold"):
        if key not in meta:
            raise ValueError(f"{key}: missing from {side}")
    kwargs = {k: meta[k] for k in ("case", "gen", "codes", "n_samples", "hidden", "threshold")}
    kwargs["window_method"] = meta.get("window", "linear")          # files before the field: linear
    if meta["arch"] == "modern":
        for key in ("norm_mean", "norm_std", "temperature", "code_temperature"):
            if key not in meta:
                raise ValueError(f"{key}: missing from {side}")
            kwargs[key] = meta[key]
    model = FaultClassifier(meta["arch"], meta["classes"], training=meta.get("training"), **kwargs)
    try:
        state = torch.load(pt, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises UnpicklingError, RuntimeError or EOFError on a bad file
        raise ValueError(f"path: {pt} is not a weights-only state_dict ({type(exc).__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
    if not isinstance(state, dict) or not all(isinstance(k, str) and isinstance(v, torch.Tensor)
                                              for k, v in state.items()):
        raise ValueError(f"state_dict: {pt} must hold a dict of tensors")
    expected = model.state_dict()
    if set(state) != set(expected):
        raise ValueError(f"state_dict: {pt} has keys {sorted(set(state) ^ set(expected))} that do not match "
                         f"the {meta['arch']} architecture of {side}")
    for k, v in state.items():
        if v.shape != expected[k].shape:
            raise ValueError(f"state_dict: {k} has shape {tuple(v.shape)}, the sidecar's architecture needs "
                             f"{tuple(expected[k].shape)}")
        if not torch.all(torch.isfinite(v)):
            raise ValueError(f"state_dict: {k} is not finite")
    model.load_state_dict(state)
    return model.eval()


def shipped_path(case: str, gen: str, arch: str = "modern") -> Path:
    """Where the shipped classifier of ``case``/``gen``/``arch`` lives (``dgenv/data``; the
    name: :func:`dgenv.cases.profiles.classifier_file`, the shipped ones: the case profile's
    ``classifier_agents``)."""
    if arch not in ARCHS:
        raise ValueError(f"arch: must be one of {ARCHS}, got {arch!r}")
    return DATA_DIR / classifier_file(case, gen, arch)


def load_shipped(case: str, gen: str, arch: str = "modern") -> FaultClassifier:
    """The shipped classifier (built by ``dgenv classifier build CASE --models-dir dgenv/data``)."""
    return load_classifier(shipped_path(case, gen, arch))


# ---------------- training ----------------
def _nguyen_widrow(layer: nn.Linear, in_range: np.ndarray, gen: torch.Generator) -> None:
    """Nguyen-Widrow initialisation of one logsig layer (Nguyen and Widrow 1990; MATLAB initnw).

    Weight magnitude ``0.7 S^(1/R)`` along random unit directions, biases spread evenly over
    ``[-mag, mag]`` (signed by the first weight), mapped onto logsig's active range [-4, 4] and
    onto the inputs' ``in_range`` (R, 2) so that every unit's active region covers the inputs.
    """
    s, r = layer.weight.shape
    mag = 0.7 * s ** (1.0 / r)
    w = torch.randn(s, r, generator=gen, dtype=torch.float64)
    w = mag * w / w.norm(dim=1, keepdim=True)
    b = mag * torch.linspace(-1.0, 1.0, s, dtype=torch.float64) * torch.sign(w[:, 0]) if s > 1 \
        else torch.zeros(1, dtype=torch.float64)
    half, mid = 0.5 * (LOGSIG_ACTIVE[1] - LOGSIG_ACTIVE[0]), 0.5 * (LOGSIG_ACTIVE[1] + LOGSIG_ACTIVE[0])
    w, b = half * w, half * b + mid
    lo = torch.as_tensor(in_range[:, 0], dtype=torch.float64)
    span = torch.as_tensor(in_range[:, 1] - in_range[:, 0], dtype=torch.float64)
    span = torch.where(span > 0, span, torch.ones_like(span))
    x = 2.0 / span
    y = -1.0 - lo * x
    b = w @ y + b
    w = w * x[None, :]
    with torch.no_grad():
        layer.weight.copy_(w.float())
        layer.bias.copy_(b.float())


def _labels(dataset: Dataset, classes) -> tuple:
    """Rows of ``dataset`` whose line is in ``classes``, and their class indices there."""
    lookup = {ln: i for i, ln in enumerate(classes)}
    mapped = np.array([lookup.get(dataset.class_lines[k], -1) for k in dataset.y_line], dtype=np.int64)
    return mapped >= 0, mapped


def _init_faithful(model: FaultClassifier, X: np.ndarray, seed: int) -> np.ndarray:
    """newff's initialisation: Nguyen-Widrow on every layer (inputs: minmax of ``X``; hidden
    layers see logsig outputs in [0, 1]), then Appendix E's ``LW{2,1}*0.01`` and ``b{2}*0.01``.
    Returns the input ranges (S, 2)."""
    gen = torch.Generator().manual_seed(int(seed))
    ranges = np.stack([X.min(axis=0), X.max(axis=0)], axis=1)
    linear = [m for m in model.body if isinstance(m, nn.Linear)]
    for i, layer in enumerate(linear):
        _nguyen_widrow(layer, ranges if i == 0 else np.tile([0.0, 1.0], (layer.in_features, 1)), gen)
    with torch.no_grad():
        linear[1].weight.mul_(0.01)
        linear[1].bias.mul_(0.01)
    return ranges


def _train_faithful(models, Xs, y, *, epochs, lr, goal, min_grad, momentum, seed, progress) -> list:
    """Table 4.7 training of several nets at once (one per DG, same targets ``eye(K)[y]``).

    The nets are stacked and run with batched matrix products; each one's SSE and gradient
    are its own (the summed loss separates), and a net that meets its stopping rule (SSE <=
    ``goal``, gradient norm < ``min_grad``, non-finite SSE) is frozen there, so the result is
    that of training each alone. Update: ``traingd`` (``dX = -lr * dSSE/dX``) or, with
    ``momentum`` mc > 0, ``traingdm`` (``dX = mc dX_prev - (1 - mc) lr dSSE/dX``).
    """
    ranges = [_init_faithful(m, X, seed) for m, X in zip(models, Xs)]
    layers = [[m for m in model.body if isinstance(m, nn.Linear)] for model in models]
    W = [torch.stack([ls[i].weight.detach() for ls in layers]).requires_grad_() for i in range(len(layers[0]))]
    B = [torch.stack([ls[i].bias.detach() for ls in layers]).requires_grad_() for i in range(len(layers[0]))]
    params = W + B
    velocity = [torch.zeros_like(p) for p in params]
    x = torch.as_tensor(np.stack(Xs), dtype=torch.float32)                      # (G, N, S)
    target = torch.eye(len(models[0].classes))[torch.as_tensor(y)][None]
    n = len(models)
    active = torch.ones(n, dtype=torch.bool)
    every = max(50, epochs // 200)                                              # about 200 history rows
    result = [{"epochs_run": 0, "stop": "epoch cap", "final_sse": float("nan"), "history": []} for _ in models]
    bar = tqdm(range(1, epochs + 1), desc=f"table-4.7 {','.join(m.gen for m in models)}", disable=not progress,
               mininterval=1.0)
    for epoch in bar:
        h = x
        for w, b in zip(W, B):
            h = torch.sigmoid(torch.baddbmm(b[:, None, :], h, w.transpose(1, 2)))
        sse = ((h - target) ** 2).sum(dim=(1, 2))
        grads = torch.autograd.grad(sse[active].sum(), params)
        with torch.no_grad():
            gnorm = torch.sqrt(sum((g ** 2).flatten(1).sum(dim=1) for g in grads))
            for g in np.flatnonzero(active.numpy()):
                rec, e = result[g], float(sse[g])
                rec.update(epochs_run=epoch, final_sse=e)
                if epoch == 1 or epoch % every == 0:
                    rec["history"].append([epoch, e, float(gnorm[g])])
                stop = "diverged" if not np.isfinite(e) else "goal" if e <= goal else \
                    "min_grad" if float(gnorm[g]) < min_grad else None
                if stop:
                    rec["stop"] = stop
                    rec["history"].append([epoch, e, float(gnorm[g])])
                    active[g] = False
            if not bool(active.any()):
                break
            mask = active.to(torch.float32)
            for p, g, v in zip(params, grads, velocity):
                m = mask.view(-1, *([1] * (p.dim() - 1)))
                v.mul_(momentum).add_(g * m, alpha=-(1.0 - momentum) * lr)
                p.add_(v * m)
            bar.set_postfix(sse=",".join(f"{float(v):.3g}" for v in sse))
    with torch.no_grad():
        for g, ls in enumerate(layers):
            for i, layer in enumerate(ls):
                layer.weight.copy_(W[i][g])
                layer.bias.copy_(B[i][g])
    for rec, rg in zip(result, ranges):
        rec["input_range"] = rg.tolist()
    return result


def _group_split(dataset, val_fraction, rng):
    """``(train_rows, val_rows)``: the validation rows are whole operating variations (load,
    fault duration within the window, resistance), all lines and codes of each, so that
    windows that are equal or nearly so never straddle the split."""
    if not (isinstance(val_fraction, float) and 0.0 < val_fraction < 1.0):
        raise ValueError(f"val_fraction: must be a float in (0, 1), got {val_fraction!r}")
    rows = np.arange(dataset.n)
    key = np.stack([dataset.load_scale, np.minimum(dataset.clearing, WINDOW_S), dataset.r_fault], axis=1).round(9)
    _, group = np.unique(key, axis=0, return_inverse=True)
    group = group.ravel()
    n_groups = group.max() + 1
    n_val = int(round(val_fraction * n_groups))
    if n_groups < 2 or n_val < 1:
        idx = rng.permutation(len(rows))
        n_val = max(1, int(round(val_fraction * len(rows))))
        return np.sort(idx[n_val:]), np.sort(idx[:n_val])
    val_groups = rng.choice(n_groups, size=n_val, replace=False)
    is_val = np.isin(group, val_groups)
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)


def _fit_temperature(logits: torch.Tensor, y: torch.Tensor) -> float:
    """Temperature minimising the negative log-likelihood on held-out logits (grid search)."""
    grid = np.exp(np.linspace(np.log(TEMPERATURE_RANGE[0]), np.log(TEMPERATURE_RANGE[1]), 161))
    with torch.no_grad():
        nll = [float(nn.functional.cross_entropy(logits / t, y)) for t in grid]
    return float(grid[int(np.argmin(nll))])


def _train_modern(model, X, y, codes, *, epochs, batch_size, lr, weight_decay, patience, val_idx, train_idx,
                  noise_std, seed, progress):
    """Adam (decoupled weight decay) with cosine decay over ``epochs``, cross-entropy on both
    heads, early stopping on the validation loss (best weights kept), then temperature scaling."""
    gen = torch.Generator().manual_seed(int(seed))
    code_index = {c: i for i, c in enumerate(model.codes)}
    yc = np.array([code_index[int(c)] for c in codes])
    xt = torch.as_tensor(X, dtype=torch.float32)
    yl, yct = torch.as_tensor(y), torch.as_tensor(yc)
    xtr, ytr, yctr = xt[train_idx], yl[train_idx], yct[train_idx]
    xva, yva, ycva = xt[val_idx], yl[val_idx], yct[val_idx]
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=epochs)
    ce = nn.functional.cross_entropy
    best, best_state, since, history = np.inf, None, 0, []
    bar = tqdm(range(1, epochs + 1), desc=f"modern {model.gen}", disable=not progress, mininterval=1.0)
    epoch = 0
    for epoch in bar:
        model.train()
        perm = torch.randperm(len(xtr), generator=gen)
        total = 0.0
        for i in range(0, len(perm), batch_size):
            j = perm[i:i + batch_size]
            xb = xtr[j]
            if noise_std > 0:
                xb = xb + noise_std * torch.randn(xb.shape, generator=gen)
            lo, co = model(xb)
            loss = ce(lo, ytr[j]) + ce(co, yctr[j])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(j)
        sched.step()
        model.eval()
        with torch.no_grad():
            lo, co = model(xva)
            val = float(ce(lo, yva) + ce(co, ycva))
            val_acc = float((lo.argmax(1) == yva).float().mean())
        history.append([epoch, total / len(xtr), val, val_acc])
        bar.set_postfix(val=f"{val:.3g}", acc=f"{val_acc:.3f}")
        if val < best - 1e-5:
            best, since = val, 0
            best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        else:
            since += 1
            if since >= patience:
                break
    if best_state is None:
        raise ValueError(f"training: the validation loss was never finite (lr {lr} too large?)")
    model.load_state_dict(best_state)
    model.eval()
    with torch.no_grad():
        lo, co = model(xva)
    model.temperature = _fit_temperature(lo, yva)
    model.code_temperature = _fit_temperature(co, ycva)
    return {"epochs_run": epoch, "best_val_loss": best, "stop": "patience" if since >= patience else "epoch cap",
            "history": history[::max(1, len(history) // 100)] + [history[-1]]}


def train_classifiers(dataset: Dataset, gens=None, arch: str = "modern", *, classes=None, seed: int = 0,
                      progress: bool = False, **options) -> dict:
    """Train one classifier per DG in ``gens`` (default: every DG of ``dataset``): ``{gen: model}``.

    ``classes``: the lines to classify (default: the dataset's); rows of other lines are left
    out. Options of ``arch="table-4.7"`` (``FAITHFUL_DEFAULTS``, Table 4.7): ``epochs``
    (100000), ``lr`` (0.01), ``goal`` (SSE 0.1), ``min_grad`` (1e-10), ``momentum`` (0, i.e.
    ``traingd``; 0.95, Table 4.7's "momentum constant", would make it ``traingdm``); the DGs'
    nets are trained together in one batched run. Options of ``arch="modern"``
    (``MODERN_DEFAULTS``): ``epochs``, ``batch_size``, ``lr`` (Adam, cosine decay),
    ``weight_decay``, ``patience`` (epochs without a better validation loss), ``val_fraction``
    (share of operating variations held out for early stopping and calibration),
    ``noise_std`` (pu, Gaussian input noise in training). Both: ``hidden``, ``threshold``.
    Each model's sidecar keeps its training record.
    """
    if arch not in ARCHS:
        raise ValueError(f"arch: must be one of {ARCHS}, got {arch!r}")
    if not isinstance(dataset, Dataset):
        raise ValueError(f"dataset: need a Dataset, got {type(dataset).__name__}")
    gens = list(dataset.gens) if gens is None else ([gens] if isinstance(gens, str) else list(gens))
    if not gens:
        raise ValueError("gen: no DG given")
    windows = {g: dataset.windows(g) for g in gens}
    classes = dataset.class_lines if classes is None else _as_lines(classes)
    rows, mapped = _labels(dataset, classes)
    missing = sorted(set(range(len(classes))) - set(mapped[rows].tolist()))
    if missing:
        raise ValueError(f"classes: no training rows for {[classes[i] for i in missing]}")
    y, codes = mapped[rows], dataset.y_code[rows]
    defaults = FAITHFUL_DEFAULTS if arch == "table-4.7" else MODERN_DEFAULTS
    model_kw = {k: options.pop(k) for k in ("hidden", "threshold") if k in options}
    unknown = set(options) - set(defaults)
    if unknown:
        raise ValueError(f"options: unknown for arch {arch!r}: {sorted(unknown)} (known: {sorted(defaults)})")
    opts = {**defaults, **options}
    case = dataset.settings.get("case", "unknown")
    window_method = dataset.window_method
    if window_method not in WINDOW_METHODS:
        raise ValueError(f"dataset: its parts were sampled by different window methods ({window_method})")
    base = {"arch": arch, "options": dict(opts, **model_kw), "seed": int(seed), "n_train_rows": int(len(y)),
            "dataset_settings": dataset.settings}
    out = {}
    if arch == "table-4.7":
        t0 = time.perf_counter()
        with torch.random.fork_rng(devices=[]):
            models = [FaultClassifier(arch, classes, case=case, gen=g, n_samples=dataset.n_samples,
                                      window_method=window_method, **model_kw)
                      for g in gens]
        records = _train_faithful(models, [windows[g][rows] for g in gens], y, seed=seed, progress=progress, **opts)
        for g, m, rec in zip(gens, models, records):
            m.training_record = {**base, **rec, "train_s": round(time.perf_counter() - t0, 2),
                                 "trained_with": gens}
            out[g] = m.eval()
        return out
    val_fraction = opts.pop("val_fraction")
    train_idx, val_idx = _group_split(dataset.subset(rows), val_fraction, np.random.default_rng(seed))
    for g in gens:
        t0 = time.perf_counter()
        X = windows[g][rows]
        f = features(X[train_idx])
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(seed))
            m = FaultClassifier(arch, classes, case=case, gen=g, n_samples=dataset.n_samples,
                                window_method=window_method, norm_mean=f.mean(axis=0),
                                norm_std=np.maximum(f.std(axis=0), 1e-4), **model_kw)
        rec = _train_modern(m, X, y, codes, val_idx=val_idx, train_idx=train_idx, seed=seed, progress=progress,
                            **opts)
        m.training_record = {**base, **rec, "n_val_rows": int(len(val_idx)), "temperature": m.temperature,
                             "code_temperature": m.code_temperature, "train_s": round(time.perf_counter() - t0, 2)}
        out[g] = m.eval()
    return out


def train_classifier(dataset: Dataset, gen: str, arch: str = "modern", *, classes=None, seed: int = 0,
                     progress: bool = False, **options) -> FaultClassifier:
    """Train the classifier of one DG ``gen`` (see :func:`train_classifiers` for the options)."""
    if not isinstance(gen, str):
        raise ValueError(f"gen: need one DG id, got {gen!r} (train_classifiers takes several)")
    return train_classifiers(dataset, [gen], arch, classes=classes, seed=seed, progress=progress, **options)[gen]


# ---------------- evaluation ----------------
def _rate(mask) -> float:
    return float(np.mean(mask)) if np.size(mask) else float("nan")


def _neighbours(model):
    """(K, K) bool: class j's fault bus is class i's or one feeder line away (feeder cases only)."""
    if model.case not in FEEDER_CASES:
        return None
    adjacent = {frozenset(ln) for ln in table_b1_lines()}
    bus = [a for a, _ in model.classes]
    return np.array([[bi == bj or frozenset((bi, bj)) in adjacent for bj in bus] for bi in bus])


def evaluate(model: FaultClassifier, dataset: Dataset) -> dict:
    """Accuracy of ``model`` on ``dataset`` (its DG's windows).

    Rows whose line is among the model's classes: ``accuracy`` (named correctly; unrecognised
    counts as wrong), ``accuracy_recognised`` (correct among the named), ``unrecognised_rate``,
    ``raw_accuracy`` (argmax, no threshold), per class and per fault code, ``code_accuracy``
    (modern), and ``confusion`` (rows: true class, columns: predicted class, last column
    unrecognised). Rows of other lines count in ``n_foreign`` and ``foreign_named_rate``.
    """
    if not isinstance(dataset, Dataset):
        raise ValueError(f"dataset: need a Dataset, got {type(dataset).__name__}")
    if dataset.n_samples != model.n_samples:
        raise ValueError(f"dataset: windows of {dataset.n_samples} samples, the model needs {model.n_samples}")
    if dataset.window_method != model.window_method:
        raise ValueError(f"dataset: windows sampled by {dataset.window_method!r}, the model was trained on "
                         f"{model.window_method!r} windows")
    X = dataset.windows(model.gen)
    known, y = _labels(dataset, model.classes)
    k = len(model.classes)
    p = model.predict_batch(X) if len(X) else {"index": np.zeros(0, int), "raw_index": np.zeros(0, int),
                                                 "code": np.zeros(0, int), "confidence": np.zeros(0)}
    idx, raw = p["index"][known], p["raw_index"][known]
    yk, ck = y[known], dataset.y_code[known]
    conf = np.zeros((k, k + 1), dtype=np.int64)
    np.add.at(conf, (yk, np.where(idx >= 0, idx, k)), 1)
    n = int(known.sum())
    named = idx >= 0
    report = {"case": model.case, "gen": model.gen, "arch": model.arch, "n": n, "threshold": model.threshold,
              "accuracy": _rate(idx == yk), "accuracy_recognised": _rate(idx[named] == yk[named]),
              "unrecognised_rate": _rate(~named), "raw_accuracy": _rate(raw == yk),
              "neighbour_accuracy": None, "classes": [f"{a}-{b}" for a, b in model.classes],
              "confusion": conf.tolist()}
    near = _neighbours(model)
    if near is not None:
        report["neighbour_accuracy"] = _rate(named & near[yk, np.where(named, idx, 0)])
    report["per_class"] = {f"{a}-{b}": {"n": int((yk == i).sum()), "accuracy": _rate(idx[yk == i] == i),
                                        "unrecognised_rate": _rate(~named[yk == i])}
                           for i, (a, b) in enumerate(model.classes)}
    report["per_code"] = {str(c): {"n": int((ck == c).sum()), "accuracy": _rate(idx[ck == c] == yk[ck == c])}
                          for c in sorted(set(ck.tolist()))}
    if model.arch == "modern":
        pc = p["code"][known]
        report["code_accuracy"] = _rate(pc == ck)
        report["code_accuracy_per_code"] = {str(c): _rate(pc[ck == c] == c) for c in sorted(set(ck.tolist()))}
    report["n_foreign"] = int((~known).sum())
    report["foreign_named_rate"] = _rate(p["index"][~known] >= 0)
    return report


# ---------------- reference build ----------------
RANGES = {"load_range": (0.9, 1.1), "clearing_range": (0.02, 0.05), "impedance_range": (0.0, 0.005)}
OUTSIDE = {"outside_low": {"load_range": (0.8, 0.9), "clearing_range": (0.01, 0.02),
                           "impedance_range": (0.005, 0.0075)},
           "outside_high": {"load_range": (1.1, 1.2), "clearing_range": (0.1, 0.2), "impedance_range": (0.005, 0.0075)}}


def reference_datasets(case: str, *, quick: bool = False, seed: int = 0, window: str = "hold",
                       progress: bool = False) -> dict:
    """The data of :func:`build_reference` (windows sampled by ``window``, see
    :func:`~dgenv.baselines.classifier_data.voltage_window`).

    ``dissertation``: Appendix E's training set, one bolted three-phase fault per class at the
    scheduled operating point, cleared in 50 ms (with the default hold the window is then the
    fault-on voltage only). ``train``: the grid over ``RANGES``: load scale 0.9, 1.0, 1.1
    (Table 4.8's 10 % load change); fault duration 20, 25, ..., 50 ms, i.e. clearings inside the
    window and at its end (any later clearing leaves the window as at 50 ms); fault resistance
    0, 0.0025, 0.005 pu (0-0.115 ohm); all four fault types. ``held_out``: the same ranges drawn
    uniformly with another seed (durations up to 100 ms), so no value sits on a grid point.
    ``outside_low``, ``outside_high``: load and resistance beyond the ranges, durations shorter
    than the grid's (low) or the dissertation's 100-200 ms (high) (``OUTSIDE``). ``quick``:
    three-phase faults only and coarse grids.
    """
    codes = (0,) if quick else FAULT_CODES
    common = {"codes": codes, "progress": progress, "window": window}
    out = {"dissertation": generate_dataset(case, codes=(0,), n_loads=1, load_range=(1.0, 1.0), n_clearings=1,
                                            clearing_range=(0.05, 0.05), n_impedances=1, impedance_range=(0.0, 0.0),
                                            seed=seed, window=window, progress=progress)}
    grid = (2, 3, 2) if quick else (3, 7, 3)
    out["train"] = generate_dataset(case, n_loads=grid[0], n_clearings=grid[1], n_impedances=grid[2], seed=seed,
                                    **RANGES, **common)
    held = dict(RANGES, clearing_range=(RANGES["clearing_range"][0], 0.1))
    out["held_out"] = generate_dataset(case, sampling="random", n_loads=1 if quick else 3,
                                       n_variations=2 if quick else 3, seed=seed + 1, **held, **common)
    for k, (name, rng) in enumerate(OUTSIDE.items()):
        out[name] = generate_dataset(case, sampling="random", n_loads=1, n_variations=1, seed=seed + 2 + k, **rng,
                                     **common)
    return out


def _plot_confusions(reports, path, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    archs = [a for a in ARCHS if any(k[0] == a for k in reports)]
    gens = sorted({g for _, g in reports})
    fig, axes = plt.subplots(len(archs), len(gens), figsize=(4.2 * len(gens), 4.0 * len(archs)), squeeze=False)
    for i, arch in enumerate(archs):
        for j, gen in enumerate(gens):
            ax, rep = axes[i][j], reports[(arch, gen)]
            m = np.asarray(rep["confusion"], dtype=float)
            m = m / np.maximum(m.sum(axis=1, keepdims=True), 1)
            ax.imshow(m, vmin=0, vmax=1, cmap="Blues", aspect="auto")
            ax.set_title(f"{arch} {gen}: accuracy {rep['accuracy']:.2f}", fontsize=9)
            ax.set_xticks(range(m.shape[1]))
            ax.set_xticklabels(rep["classes"] + ["none"], rotation=90, fontsize=5)
            ax.set_yticks(range(m.shape[0]))
            ax.set_yticklabels(rep["classes"], fontsize=5)
            ax.set_xlabel("predicted (none: unrecognised)", fontsize=7)
            ax.set_ylabel("true line", fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _fmt(x):
    return "n/a" if x is None or (isinstance(x, float) and not np.isfinite(x)) else f"{100 * x:.1f}%"


SET_NAMES = ("dissertation", "train", "held_out", "outside_low", "outside_high")


def _write_report(path, case, quick, sets, metrics, timings, files):
    out = [f"# Disturbance classifier, reference build: {case}{' (quick)' if quick else ''}", "",
           "Written by `dgenv.baselines.classifier.build_reference`; see docs/classifier.md for the method.",
           "Accuracy: the share of windows whose line is named correctly (unrecognised counts as wrong).", "",
           "## Data", "", "| set | windows | sampling | load scales | fault durations (s) | fault r (pu) | codes "
           "| generation (s) |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, ds in sets.items():
        st = ds.settings
        out.append(f"| {name} | {ds.n} | {st['sampling']} | {', '.join(f'{x:.3f}' for x in st['loads'])} "
                   f"| {st['clearing_range']} | {st['impedance_range']} | {st['codes']} | {st['generation_s']} |")
    out += ["", "## Accuracy", "",
            "| arch | DG | trained on | dissertation 22 | train grid | held-out | outside low | outside high "
            "| held-out raw (no threshold) | held-out unrecognised | held-out right when named | held-out fault type "
            "| training |", "| --- " * 13 + "|"]
    for m in metrics.values():
        h, rec = m["held_out"], m["training"]
        out.append(f"| {m['arch']} | {m['gen']} | {m['trained_on']} | {_fmt(m['dissertation']['accuracy'])} "
                   f"| {_fmt(m['train']['accuracy'])} | {_fmt(h['accuracy'])} | {_fmt(m['outside_low']['accuracy'])} "
                   f"| {_fmt(m['outside_high']['accuracy'])} "
                   f"| {_fmt(h['raw_accuracy'])} | {_fmt(h['unrecognised_rate'])} | {_fmt(h['accuracy_recognised'])} "
                   f"| {_fmt(h.get('code_accuracy'))} | {rec['stop']} after {rec['epochs_run']} epochs, "
                   f"{rec['train_s']} s |")
    first = next(iter(metrics.values()))
    for title, key in (("Held-out accuracy per line", "per_class"), ("Held-out accuracy per fault type (PST code)",
                                                                     "per_code")):
        out += ["", f"## {title}", "", "| | " + " | ".join(f"{m['arch']} {m['gen']}" for m in metrics.values())
                + " |", "| --- |" + " --- |" * len(metrics)]
        for cls in first["held_out"][key]:
            out.append(f"| {cls} | " + " | ".join(_fmt(m["held_out"][key][cls]["accuracy"])
                                                  for m in metrics.values()) + " |")
    out += ["", "Confusion matrices on the held-out set: `confusion.png`.", "",
            f"Models: {', '.join(f'`{f}`' for f in files)}.", "", f"Timings (s): `{json.dumps(timings)}`.", ""]
    Path(path).write_text("\n".join(out), encoding="utf-8")


def build_reference(case: str, out_dir, *, quick: bool = False, seed: int = 0, models_dir=None,
                    faithful_epochs: int = None, window: str = "hold", progress: bool = True) -> dict:
    """Generate the data, train both architectures for every DG of ``case``, evaluate, report.

    Data: :func:`reference_datasets`. The modern net of each DG is trained on ``train``; the
    Table 4.7 nets on ``dissertation`` (Appendix E's protocol: 22 patterns, one per line),
    with every Table 4.7 setting except the epoch cap ``faithful_epochs`` (default 20000,
    500 with ``quick``; 100000 is Table 4.7's). Every model is evaluated on five sets.
    Writes to ``out_dir``: ``data/<set>.npz/.json``, ``metrics.json``, ``report.md``,
    ``confusion.png`` (held-out); the models go to ``models_dir`` (default
    ``out_dir/models``) as ``classifier_<case>_<gen>_<arch>.pt/.json``. Returns the metrics.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    models_dir = out / "models" if models_dir is None else Path(models_dir)
    models_dir.mkdir(parents=True, exist_ok=True)
    if faithful_epochs is None:
        faithful_epochs = 500 if quick else 20000
    timings = {}
    t0 = time.perf_counter()
    sets = reference_datasets(case, quick=quick, seed=seed, window=window, progress=progress)
    timings["data"] = round(time.perf_counter() - t0, 1)
    for name, ds in sets.items():
        ds.save(out / "data" / name)
    t1 = time.perf_counter()
    modern = train_classifiers(sets["train"], arch="modern", seed=seed, progress=progress,
                               **({"epochs": 150} if quick else {}))
    trained = {("modern", g): m for g, m in modern.items()}
    timings["modern"] = round(time.perf_counter() - t1, 1)
    t1 = time.perf_counter()
    trained.update({("table-4.7", g): m for g, m in train_classifiers(sets["dissertation"], arch="table-4.7",
                                                                      seed=seed, progress=progress,
                                                                      epochs=faithful_epochs).items()})
    timings["table-4.7"] = round(time.perf_counter() - t1, 1)
    metrics, confusions, files = {}, {}, []
    for (arch, gen), model in sorted(trained.items(), key=lambda kv: (ARCHS.index(kv[0][0]), kv[0][1])):
        path = model.save(models_dir / classifier_file(case, gen, arch))
        files += [path.name, path.with_suffix(".json").name]
        rec = {k: v for k, v in model.training_record.items() if k not in ("history", "dataset_settings",
                                                                          "input_range")}
        m = {"arch": arch, "gen": gen, "trained_on": "train" if arch == "modern" else "dissertation",
             "file": str(path), "file_bytes": path.stat().st_size, "training": rec}
        m.update({name: evaluate(model, sets[name]) for name in SET_NAMES})
        metrics[f"{arch}/{gen}"] = m
        confusions[(arch, gen)] = m["held_out"]
    timings["total"] = round(time.perf_counter() - t0, 1)
    summary = {"format": "dgenv-classifier-metrics", "schema_version": SCHEMA_VERSION, "case": case, "quick": quick,
               "seed": seed, "faithful_epochs": faithful_epochs, "window": window, "timings_s": timings,
               "datasets": {k: {"n": v.n, "settings": v.settings} for k, v in sets.items()}, "models": metrics}
    _atomic_write(out / "metrics.json", lambda fh: json.dump(summary, fh, indent=1), binary=False)
    _plot_confusions(confusions, out / "confusion.png", f"{case}: held-out variations (rows normalised)")
    _write_report(out / "report.md", case, quick, sets, metrics, timings, files)
    return summary


# ---------------- command line ----------------
def cmd_classifier(args) -> int:
    if args.action == "build":
        if args.threads < 0:
            raise ValueError(f"--threads: must be >= 0, got {args.threads}")
        if args.threads:
            torch.set_num_threads(args.threads)
        s = build_reference(args.case, args.out, quick=args.quick, seed=args.seed, models_dir=args.models_dir,
                            faithful_epochs=args.faithful_epochs, window=args.window, progress=not args.no_progress)
        for key, m in s["models"].items():
            print(f"{key}: " + ", ".join(f"{name} {_fmt(m[name]['accuracy'])}" for name in SET_NAMES))
        print(f"wrote {Path(args.out) / 'report.md'} ({s['timings_s']['total']} s)")
        return 0
    usage = "classifier eval takes MODEL (a classifier .pt) then DATA (a dataset .npz)"
    if Path(args.model).suffix == ".npz" or Path(args.data).suffix == ".pt":
        raise ValueError(f"arguments: MODEL is {args.model} and DATA is {args.data}; {usage}: swapped?")
    try:
        model = load_classifier(args.model)
    except ValueError as exc:
        raise ValueError(f"MODEL: {exc} ({usage})") from None
    try:
        data = load_dataset(args.data)
    except ValueError as exc:
        raise ValueError(f"DATA: {exc} ({usage})") from None
    rep = evaluate(model, data)
    if args.json:
        print(json.dumps(rep, indent=1))
    else:
        print(f"{model.arch} {model.case}/{model.gen} on {rep['n']} windows: accuracy {_fmt(rep['accuracy'])}, "
              f"recognised-only {_fmt(rep['accuracy_recognised'])}, unrecognised {_fmt(rep['unrecognised_rate'])}"
              + (f", fault type {_fmt(rep['code_accuracy'])}" if "code_accuracy" in rep else ""))
        for cls, r in rep["per_class"].items():
            print(f"  {cls:>7}: {_fmt(r['accuracy']):>6} of {r['n']}")
    return 0


def add_cli(sub) -> None:
    """Register ``dgenv classifier build CASE --out DIR [--quick]`` and ``dgenv classifier eval MODEL DATA``."""
    p = sub.add_parser("classifier", help="disturbance classifier of the local agents (Table 4.7 and modern)")
    act = p.add_subparsers(dest="action", required=True)
    b = act.add_parser("build", help="generate data, train both nets for every DG, evaluate, write a report")
    b.add_argument("case", help="feeder case, e.g. ieee37_3mt")
    b.add_argument("--out", required=True, help="output directory (data, report.md, metrics.json, confusion.png)")
    b.add_argument("--models-dir", help="where the models go (default OUT/models; dgenv/data for the shipped ones)")
    b.add_argument("--quick", action="store_true", help="small data and short training (smoke test)")
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--faithful-epochs", type=int,
                   help="epoch cap of the Table 4.7 trainer (default 20000, quick 500; Table 4.7: 100000)")
    b.add_argument("--threads", type=int, default=1,
                   help="torch CPU threads (default 1: the nets are small; 0: torch's default)")
    b.add_argument("--window", choices=WINDOW_METHODS, default="hold",
                   help="how the 80 samples are taken from the record (hold: causal, the default; linear: "
                        "interpolation, as the first shipped models)")
    b.add_argument("--no-progress", action="store_true", help="no progress bars")
    e = act.add_parser("eval", help="evaluate a saved classifier on a saved dataset")
    e.add_argument("model", help="classifier .pt (with its .json sidecar)")
    e.add_argument("data", help="dataset .npz (with its .json sidecar)")
    e.add_argument("--json", action="store_true", help="print the full report as JSON")
    p.set_defaults(func=cmd_classifier)
