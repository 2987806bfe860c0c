"""Former name of :mod:`endoik.config` (model files, problem files, model specs), kept so that
``from endoik.modelfile import load_model`` goes on working."""

from .config import (
    BASIS_KINDS,
    PROBLEM_KEYS,
    build_problem,
    default_basis,
    load_model,
    load_problem_file,
    make_basis,
    model_from_dict,
    model_to_toml,
    parse_number,
    platform_basis,
    resolve_model,
)

__all__ = ["BASIS_KINDS", "PROBLEM_KEYS", "build_problem", "default_basis", "load_model",
           "load_problem_file", "make_basis", "model_from_dict", "model_to_toml",
           "parse_number", "platform_basis", "resolve_model"]
