"""Column layout of the batched parameter and state arrays.

Every machine slot ``g`` of a scenario ``b`` owns one row in each of the parameter arrays
(``mach[b, g, :]``, ``exc[b, g, :]``, ``pss[b, g, :]``, ``gov[b, g, :]``) and ``NSTATE``
consecutive states ``x[b, g, :]``. The constants below name the columns; the compiled
kernels use them as compile-time constants; each model's declaration
(``dgenv.sim.models``) names the columns of its settable fields for ``Simulator.set_param``.
Quantities are per unit on the system base unless stated.
"""

# ---- machine parameters (GENROU / GENCLS, converted to the system base) ----
M_M, M_D, M_RA, M_XL, M_XD, M_XQ, M_XD1, M_XQ1, M_XD2 = 0, 1, 2, 3, 4, 5, 6, 7, 8
M_TD10, M_TQ10, M_TD20, M_TQ20, M_FN = 9, 10, 11, 12, 13
M_GD1, M_GQ1, M_GD2, M_GQ2, M_ISROU = 14, 15, 16, 17, 18
M_YNR, M_YNI = 19, 20                   # Norton admittance 1/(ra + j*xd2), derived
M_KIND = 21                             # the machine model's type code (MACH_<model>)
M_TLA, M_TLB, M_TLC = 22, 23, 24        # motor load torque a + b*slip + c*slip^2 (system base)
# solid oxide fuel cell with its power conditioning unit (SOFC kind; models/sofc.py)
M_FC_N0, M_FC_T, M_FC_E0, M_FC_R, M_FC_KR = 25, 26, 27, 28, 29
M_FC_KH2, M_FC_KH2O, M_FC_KO2, M_FC_TH2, M_FC_TH2O, M_FC_TO2, M_FC_RHO = 30, 31, 32, 33, 34, 35, 36
M_FC_TE, M_FC_TF, M_FC_UMAX, M_FC_UMIN, M_FC_UOPT = 37, 38, 39, 40, 41
M_FC_KPP, M_FC_KIP, M_FC_KPV, M_FC_KIV, M_FC_TM, M_FC_MMIN, M_FC_MMAX = 42, 43, 44, 45, 46, 47, 48
M_FC_KV, M_FC_PREF, M_FC_VREF, M_FC_PBASE = 49, 50, 51, 52
N_MACH = 53
# SOFC slot states: X_DELTA = power-PI integral (inverter angle, rad), X_OMEGA = 1 (fixed),
# then modulation-PI integral, filtered P and V, stack current (A), hydrogen inflow (kmol/s),
# partial pressures of H2, O2, H2O (atm).
FC_XIV, FC_PM, FC_VM, FC_I, FC_QH2, FC_PH2, FC_PO2, FC_PH2O = 2, 3, 4, 5, 6, 7, 8, 9
# An induction motor (Motor3) occupies a machine slot: ra = rs, xd = x0 (open-circuit
# reactance), xd2 = x1 (transient reactance), Td10 = T10, X_OMEGA = rotor speed 1 - slip,
# X_E1D / X_E1Q = the transient EMF; delta stays 0 (the motor frame is the network frame).

# ---- exciter parameters: type code (models.REGISTRY assigns it), reference, then per-model fields ----
E_TYPE, E_VREF, E_VF0 = 0, 1, 2
E_SEXS_TATB, E_SEXS_TB, E_SEXS_K, E_SEXS_TE, E_SEXS_EMIN, E_SEXS_EMAX = 3, 4, 5, 6, 7, 8
E_ST1_TR, E_ST1_VIMAX, E_ST1_VIMIN, E_ST1_TC, E_ST1_TB, E_ST1_KA = 9, 10, 11, 12, 13, 14
E_ST1_TA, E_ST1_VRMAX, E_ST1_VRMIN, E_ST1_KC, E_ST1_KF, E_ST1_TF = 15, 16, 17, 18, 19, 20
N_EXC = 21
EXC_NONE = 0                            # no exciter: constant field voltage

# ---- stabiliser parameters (IEEEST, speed input, no filter) ----
P_ON, P_T1, P_T2, P_T3, P_T4, P_T5, P_T6, P_KS = 0, 1, 2, 3, 4, 5, 6, 7
P_LSMAX, P_LSMIN, P_VCU, P_VCL = 8, 9, 10, 11
N_PSS = 12

# ---- turbine-governor parameters: type code, torque conversion, then per-model fields ----
G_TYPE, G_TM0, G_KT = 0, 1, 2          # G_TM0: constant torque (system base) when no governor;
#                                        G_KT: Tn / Sb, turbine-to-system base factor
G_GAST_R, G_GAST_VMAX, G_GAST_VMIN, G_GAST_KT, G_GAST_AT = 3, 4, 5, 6, 7
G_GAST_T1, G_GAST_T2, G_GAST_T3, G_GAST_DT, G_GAST_PREF = 8, 9, 10, 11, 12
G_RW_K6, G_RW_K3, G_RW_A, G_RW_B, G_RW_C, G_RW_TF, G_RW_KF = 13, 14, 15, 16, 17, 18, 19
G_RW_ECR, G_RW_TCD, G_RW_AF2, G_RW_BF2, G_RW_CF2, G_RW_FD0 = 20, 21, 22, 23, 24, 25
G_PI_ON, G_PI_KP, G_PI_KI, G_PI_KW, G_PI_UMIN, G_PI_UMAX, G_PI_PREF = 26, 27, 28, 29, 30, 31, 32
G_RG_ON, G_RG_W, G_RG_X, G_RG_Y, G_RG_Z, G_RG_FMIN, G_RG_FMAX = 33, 34, 35, 36, 37, 38, 39
G_PI_WS, G_PI_WTI, G_PI_WSLIP = 40, 41, 42     # LFPI speed mode while the unit is disconnected
N_GOV = 43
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
    if name == "COLUMNS":
        return {s.name: dict(s.columns) for s in REGISTRY.values() if s.columns}
    if name == "FAMILY_OF":
        return {s.name: s.family for s in REGISTRY.values() if s.columns}
    prefix, _, model = name.partition("_")
    family = {"MACH": "mach", "EXC": "exc", "GOV": "gov"}.get(prefix)
    spec = next((s for s in REGISTRY.values() if s.name.upper() == model), None) if family else None
    if spec is not None and spec.family == family and spec.typed:
        return spec.code
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
