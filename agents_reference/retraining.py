"""The global agent's classifier retraining: dissertation section 3.5.3 ("it runs the NN training
to include the new disturbance in the local NN. The designed settings and trained networks will
be passed to LCAs via the information base").

The global agent owns the trainer (``GlobalControlAgent(trainer=...)``, or
``MASPolicy(trainer=...)``, which hands it to the global agent) and calls it at every episode end
(:meth:`agents_reference.global_agent.GlobalControlAgent.end_episode`, after its GPSO design).
After an episode, :meth:`ClassifierTrainer.retrain` takes the local agents whose classifier did
not name the disturbance the global agent recorded (the scenario's fault: bus, line, fault
type) and trains their networks again on the reference training grid
(:func:`dgenv.baselines.classifier_data.generate_dataset` with its defaults, the data the shipped
networks learned from) plus windows of the recorded disturbance with variations around it
(load, fault duration, fault resistance: :data:`VARIATIONS`), all simulated in one batched run.
A disturbance at a bus no class covers (Appendix E's deleted lines) becomes a new class: the
network gets one more output. The new networks replace the old ones in the agents' classifier
table (and are saved if a directory is given), so the next episode's local agents use them.

Choices: networks are retrained from scratch with the same seed and options as the shipped
ones (``arch="modern"``; a fine-tuned copy would forget less predictably), and the recorded
disturbance's windows are repeated :data:`REPEAT` times so that a handful of windows weigh
against the 5,544 of the grid (about 4 % of the rows after repetition).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dgenv.baselines.classifier import evaluate, train_classifier
from dgenv.baselines.classifier_data import FAULT_CODES, Dataset, generate_dataset
from dgenv.cases.profiles import classifier_file

VARIATIONS = dict(n_loads=3, n_variations=8)    # 24 windows per recorded disturbance and DG
REPEAT = 10
CLEARING_SPAN = 0.015    # s: fault durations drawn within +- this of the recorded one (>= 10 ms)
LOAD_SPAN = 0.05         # relative: load scales within +- 5 % of the recorded one


def _relabel(ds: Dataset, classes: list) -> Dataset:
    """``ds`` with its labels re-indexed into ``classes`` (a superset of its own)."""
    index = {c: i for i, c in enumerate(classes)}
    lut = np.array([index[c] for c in ds.class_lines], dtype=np.int64)
    return Dataset(ds.X, lut[ds.y_line], ds.y_code, ds.load_scale, ds.clearing, ds.r_fault,
                   np.array(classes), ds.gens, dict(ds.settings))


def _trained_dt(model):
    """The record step (s) of the data ``model`` was trained on (None: the case's default)."""
    settings = model.training_record.get("dataset_settings", {})
    for part in [settings] + list(settings.get("parts", [])):
        if part.get("dt") is not None:
            return float(part["dt"])
    return None


class ClassifierTrainer:
    """Retrains the local classifiers of ``case`` for disturbances they did not recognise.

    ``classifiers``: the agents' table ``{agent: FaultClassifier}`` (updated in place);
    ``models_dir``: where to save retrained networks (None: keep them in memory only);
    ``options``: training options of :func:`dgenv.baselines.classifier.train_classifiers`
    (e.g. ``epochs`` for a quick run); ``seed``: data and training seed.
    """

    def __init__(self, case: str, classifiers: dict, *, models_dir=None, seed: int = 0, progress: bool = False,
                 **options):
        self.case, self.classifiers = case, classifiers
        self.models_dir = Path(models_dir) if models_dir is not None else None
        self.seed, self.progress, self.options = int(seed), progress, options
        self._base = None
        self.history = []

    @staticmethod
    def _class_of(classes: list, a: int, b: int):
        """The class of a fault at bus ``a`` (classes are one per fault bus), or None."""
        return next((c for c in classes if c[0] == a), None)

    def misclassified(self, scenario, reports: dict) -> list:
        """Agents whose report did not name the recorded fault's class and type."""
        fc = scenario.fault_class
        if fc is None or fc[2] not in FAULT_CODES:
            return []
        a, b, code = fc
        out = []
        for agent, rep in reports.items():
            clf = self.classifiers[agent]
            want = self._class_of(list(clf.classes), a, b)
            named = tuple(rep["line"]) if rep.get("line") is not None else None
            if rep.get("t_on") is None:
                continue                       # the agent saw no violation: nothing to classify
            if want is None or named != want or (rep.get("code") is not None and rep["code"] != code):
                out.append(agent)
        return out

    def _base_data(self, dt: float, window: str) -> Dataset:
        if self._base is None:
            self._base = generate_dataset(self.case, seed=self.seed, dt=dt, window=window, progress=self.progress)
        return self._base

    def retrain(self, scenario, reports: dict) -> dict:
        """Retrain the networks of the agents that missed ``scenario``'s fault; returns a record."""
        agents = self.misclassified(scenario, reports)
        rec = {"scenario": scenario.id, "retrained": agents, "fault_class": scenario.fault_class}
        if not agents:
            rec["action"] = "every classifier named the disturbance (or none saw it): nothing to retrain"
            self.history.append(rec)
            return rec
        a, b, code = scenario.fault_class
        d = next(d for d in scenario.disturbances if d.pst_code is not None)
        ref = self.classifiers[agents[0]]
        dt = _trained_dt(ref)
        base = self._base_data(dt, ref.window_method)
        classes = list(ref.classes)
        target = self._class_of(classes, a, b)
        if target is None:
            target = (int(a), int(b))
            classes = classes + [target]
        dur = float(d.t_off - d.t_on)
        new = generate_dataset(
            self.case, gen=list(base.gens), lines=[target], codes=[int(code)], sampling="random", seed=self.seed + 1,
            load_range=(scenario.load_scale * (1 - LOAD_SPAN), scenario.load_scale * (1 + LOAD_SPAN)),
            clearing_range=(max(0.01, dur - CLEARING_SPAN), dur + CLEARING_SPAN),
            impedance_range=(float(d.r), float(d.r) + 0.0025),
            t_on=float(base.settings.get("t_on", 0.1)), mode=d.mode, dt=dt, window=ref.window_method,
            progress=self.progress, **VARIATIONS)
        new = _relabel(new, classes)
        data = Dataset.concat([_relabel(base, classes)] + [new] * REPEAT)
        rec["new_windows"] = new.n
        rec["new_class"] = target not in list(ref.classes)
        rec["agents"] = {}
        for agent in agents:
            old = self.classifiers[agent]
            before = None if rec["new_class"] else evaluate(old, new)
            model = train_classifier(data, agent, "modern", classes=classes, seed=self.seed, progress=self.progress,
                                     **self.options)
            after = evaluate(model, new)
            self.classifiers[agent] = model
            info = {"accuracy_before": None if before is None else before["accuracy"],
                    "accuracy_after": after["accuracy"], "classes": len(classes)}
            if self.models_dir is not None:
                info["file"] = str(model.save(self.models_dir / classifier_file(self.case, agent, "modern")))
            rec["agents"][agent] = info
        rec["action"] = f"retrained {', '.join(agents)} on {target[0]}-{target[1]} code {code}"
        self.history.append(rec)
        return rec


__all__ = ["ClassifierTrainer"]
