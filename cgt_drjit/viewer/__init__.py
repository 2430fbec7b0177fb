"""The interactive viewer: ``cgt-view SCENE|SERIES`` serves a page in the browser whose
frames are rendered here by :func:`cgt_drjit.render.render` (see :mod:`.app`).

Modules: :mod:`.state` (what a page may change, and the checks), :mod:`.camera_sync`
(the page's camera as ours), :mod:`.scene` (data and per-step grids), :mod:`.frames`
(the render thread: progressive stages, latest request only), :mod:`.app` (the viser
server and widgets), :mod:`.cli` (the command).
"""

from .state import Limits, ViewError, ViewSettings

__all__ = ["Limits", "ViewError", "ViewSettings"]
