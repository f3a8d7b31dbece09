"""Scene builders: the meshes, fluids and boundaries a demo starts from.

One job: turn a few geometric and physical parameters (SI units) into ready
solvers, with the paper's values as defaults where a scene has them. The mesh
scripts are :mod:`gransuspension.meshes` (gmsh API).

- :func:`fluid_box`, :func:`box_walls` (:mod:`.boxes`): a closed box of fluid;
- :class:`ChannelParams`, :class:`HopperParams` (:mod:`.params`): the drag
  scenes' parameters, frozen dataclasses checked in one place;
- :func:`channel_scene`, :func:`hopper_scene` (:mod:`.channel`,
  :mod:`.hopper`): the paper's drag scenes (Sect. 3-4), a cylinder in a
  vertical channel (dry or immersed) or hopper (dry), 2D or 3D, returning a
  :class:`ChannelScene` / :class:`HopperScene` whose :meth:`~DragScene.run`
  (:mod:`.drag`) records the drag on the cylinder every step (Eq. 24), the
  fluid's own force apart, the stress field (Eq. 25) with its Janssen fit
  (Eq. 26-29) and the dimensionless numbers (Eq. 30, 34), in a
  :class:`DragRun` (:mod:`.records`);
- :func:`channel_drag_case`, :func:`hopper_drag_case`: one run as a flat
  dict, the case functions of :mod:`gransuspension.sweeps`;
- :func:`flushed_bed` (:mod:`.bed`): fluid through a fixed bed of grains, the
  pressure drop against the drag law (Eq. 19), the coupling's permeability check;
- :func:`scene_from_file` (:mod:`.files`): a scene from a TOML parameter file,
  what ``python -m gransuspension run scene.toml`` runs.
"""

from gransuspension.scenes.bed import BedRun, flushed_bed
from gransuspension.scenes.boxes import box_walls, fluid_box
from gransuspension.scenes.channel import ChannelScene, channel_drag_case, channel_scene
from gransuspension.scenes.drag import DragScene
from gransuspension.scenes.hopper import HopperScene, hopper_drag_case, hopper_scene
from gransuspension.scenes.params import ChannelParams, HopperParams, SceneParams
from gransuspension.scenes.records import DragRun, StressSnapshot

__all__ = [
    "BedRun",
    "ChannelParams",
    "ChannelScene",
    "DragRun",
    "DragScene",
    "HopperParams",
    "HopperScene",
    "SceneParams",
    "StressSnapshot",
    "box_walls",
    "channel_drag_case",
    "channel_scene",
    "fluid_box",
    "flushed_bed",
    "hopper_drag_case",
    "hopper_scene",
]
