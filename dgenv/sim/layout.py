"""Column layout of the batched parameter and state arrays: what each family has in common.

Every machine slot ``g`` of a scenario ``b`` owns one row in each of the parameter arrays
(``mach[b, g, :]``, ``exc[b, g, :]``, ``pss[b, g, :]``, ``gov[b, g, :]``) and ``NSTATE``
consecutive states ``x[b, g, :]``. This module names the row widths and the columns every model
of a family shares (the type code, references, the machine quantities the network interface
reads); the compiled kernels use them as compile-time constants. Each device model names its own
columns, after its family's common ones, in its module (``dgenv.sim.models.<model>``, e.g.
``tgov1.C_R``), and its declaration names the columns of its settable fields (``COLUMNS`` below,
used by ``Simulator.set_param``). Quantities are per unit on the system base unless stated.

A ROWEN governor row also holds the columns of the LFPI or RGOV that drives it, so the columns
of these three models do not overlap; the comments below say which columns each model uses.
"""

# ---- machine parameters, converted to the system base ----
# Common to the machine models that run on the GENROU kernel (GENROU, GENCLS) and to the
# induction motor (Motor3: ra = rs, xd = x0 open-circuit reactance, xd2 = x1 transient reactance,
# Td10 = T10); an SOFC fills M_M, M_XD2 (its coupling reactance), M_FN, M_YNR, M_YNI and M_KIND.
# Columns 3, 16 and 17 (leakage reactance, subtransient coefficients gd2, gq2) are GENROU's own.
M_M, M_D, M_RA, M_XD, M_XQ, M_XD1, M_XQ1, M_XD2 = 0, 1, 2, 4, 5, 6, 7, 8
M_TD10, M_TQ10, M_TD20, M_TQ20, M_FN = 9, 10, 11, 12, 13
M_GD1, M_GQ1, M_ISROU = 14, 15, 18      # gd1, gq1 (1 where xd2 = xd1); M_ISROU 1: the flux states move
M_YNR, M_YNI = 19, 20                   # Norton admittance 1/(ra + j*xd2), derived
M_KIND = 21                             # the machine model's type code (MACH_<model>)
N_MACH = 53                             # 22-24: Motor3's own columns, 25-52: the SOFC's
# A machine slot's states: X_DELTA, X_OMEGA, ... below; an induction motor (Motor3) keeps
# X_OMEGA = rotor speed 1 - slip and X_E1D / X_E1Q = the transient EMF, with delta 0 (the motor
# frame is the network frame); an SOFC names its own states (sofc.X_*).

# ---- exciter parameters: type code (models.REGISTRY assigns it), reference, initial field voltage ----
E_TYPE, E_VREF, E_VF0 = 0, 1, 2
N_EXC = 21                              # 3-8: SEXS's own columns, 9-20: EXST1's
EXC_NONE = 0                            # no exciter: constant field voltage

# ---- stabiliser parameters: the row is the model's own (IEEEST, ieeest.C_*) ----
N_PSS = 12

# ---- turbine-governor parameters: type code, torque conversion, then per-model fields ----
G_TYPE, G_TM0, G_KT = 0, 1, 2          # G_TM0: constant torque (system base) when no governor;
#                                        G_KT: Tn / Sb, turbine-to-system base factor
N_GOV = 43                              # 3-12: GAST's or TGOV1's own columns; a ROWEN row: 13-25
#                                         ROWEN's, 26-32 and 40-42 LFPI's, 33-39 RGOV's
GOV_NONE = 0                            # no governor: constant torque

# ---- states per machine slot ----
# The machine block's first states, common to every machine model; the block lengths, the
# controller blocks' first states ``X_EXC``, ``X_PSS``, ``X_GOV``, the slot length ``NSTATE`` and
# ``STATE_NAMES`` are sized from the model declarations (``models.slot_layout``) and read from
# this module like the constants above.
X_DELTA, X_OMEGA, X_E1Q, X_E1D, X_E2D, X_E2Q = 0, 1, 2, 3, 4, 5

# the column of each typed family's row that holds the model's type code
TYPE_COLUMN = {"mach": M_KIND, "exc": E_TYPE, "gov": G_TYPE}


_SLOT_NAMES = ("X_EXC", "X_PSS", "X_GOV", "NSTATE", "BLOCK_LENGTH", "STATE_NAMES")


def __getattr__(name):
    """Names read from the model declarations (``dgenv.sim.models``): the slot layout
    (``X_EXC``, ``X_PSS``, ``X_GOV``, ``NSTATE``, ``BLOCK_LENGTH``, ``STATE_NAMES``, kept here
    once computed), ``COLUMNS`` (model -> settable field -> column), ``FAMILY_OF`` (model ->
    parameter array) and ``MACH_<MODEL>`` / ``EXC_<MODEL>`` / ``GOV_<MODEL>`` (the type code the
    registry assigned to a machine, exciter or governor model; the model name in capitals)."""
    from .models import REGISTRY, slot_layout

    if name in _SLOT_NAMES:
        globals().update(slot_layout())
        return globals()[name]
    if name == "COLUMNS":          # kept once computed: callers read it inside loops
        globals()["COLUMNS"] = {s.name: dict(s.columns) for s in REGISTRY.values() if s.columns}
        return globals()["COLUMNS"]
    if name == "FAMILY_OF":
        return {s.name: s.family for s in REGISTRY.values() if s.columns}
    prefix, _, model = name.partition("_")
    family = {"MACH": "mach", "EXC": "exc", "GOV": "gov"}.get(prefix)
    spec = next((s for s in REGISTRY.values() if s.name.upper() == model), None) if family else None
    if spec is not None and spec.family == family and spec.typed:
        return spec.code
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
