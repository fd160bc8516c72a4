"""Muscle synergies: NMF, VAF, the number of synergies, and similarity between sets.

Sees matrices (samples x muscles), never files or OpenSim.
"""

from synergysim.synergies.nmf import NMFResult, check_matrix, fit_nmf
from synergysim.synergies.rank import VAF_THRESHOLD, SynergyResult, choose_n_synergies, extract_synergies
from synergysim.synergies.similarity import SynergyMatch, cosine_similarity_matrix, match_synergies, synergy_similarity
from synergysim.synergies.vaf import vaf, vaf_per_muscle

__all__ = [
    "NMFResult", "SynergyMatch", "SynergyResult", "VAF_THRESHOLD", "check_matrix", "choose_n_synergies",
    "cosine_similarity_matrix", "extract_synergies", "fit_nmf", "match_synergies", "synergy_similarity", "vaf",
    "vaf_per_muscle",
]
