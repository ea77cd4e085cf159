"""Networks and policies (acting only; a saved policy needs no trainer)."""

from apprentice.nn.policy import FunctionPolicy, Policy, RandomPolicy, load_policy, register_kind

__all__ = [
    "FunctionPolicy",
    "MixturePolicy",
    "Policy",
    "RandomPolicy",
    "TorchPolicy",
    "load_policy",
    "register_kind",
]


def __getattr__(name: str) -> object:
    # TorchPolicy imports torch; keep `import apprentice.nn` light for data-only use.
    if name == "TorchPolicy":
        from apprentice.nn.torch_policy import TorchPolicy

        return TorchPolicy
    if name == "MixturePolicy":
        from apprentice.nn.mixture import MixturePolicy

        return MixturePolicy
    raise AttributeError(name)
