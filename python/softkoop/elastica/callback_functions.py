"""``elastica.callback_functions`` layout: ``from softkoop.elastica.callback_functions import
...``."""

from ._callbacks import CallBackBaseClass, MyCallBack
from ._unsupported import missing_names

__all__ = ["CallBackBaseClass", "MyCallBack"]
__getattr__ = missing_names(
    "softkoop.elastica.callback_functions", {"ExportCallBack": "the file-writing callback"}
)
