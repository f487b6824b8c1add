"""Shipped systems as data files, the loader that validates them, and each environment case's
profile (:mod:`dgenv.cases.profiles`: what the package knows about a case besides its file)."""

from .loader import DATA_DIR, Case, CaseError, list_cases, load_case
from .profiles import PROFILES, CaseProfile, profile

__all__ = ["Case", "CaseError", "CaseProfile", "DATA_DIR", "PROFILES", "list_cases", "load_case", "profile"]
