"""flexarm runtime: the compiled two-link elastic arm model and its controllers."""
from .params import ArmParams
from .model import Model, StaleModelError, load_model

__all__ = ["ArmParams", "Model", "StaleModelError", "load_model"]
__version__ = "0.1.0"
