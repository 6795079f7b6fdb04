"""
The add-on's preferences (Preferences > Add-ons > molod): the Dask scheduler that imports
cluster their pages on, and the memory limit within which they build out of core.

Empty (the default) builds in local processes, as ``preprocess build`` does without
``--scheduler``; ``local`` starts a ``LocalCluster`` on this machine for each build; and
``tcp://HOST:PORT`` sends the pages to a running ``dask scheduler``. The file built is the
same byte for byte. The setting is checked as it is shown and again by each import
(:func:`~..core.import_job.scheduler_argument`), each time as one line that says where the
setting is (:data:`PLACE`).

The memory limit (empty: in memory) builds the deposited model of an mmCIF file out of core
(``build --memory-limit``), into the same file; other imports build in memory
(:func:`~..core.import_job.memory_limit_argument`).

Preferences exist only where molod is enabled as an add-on or extension; where it is only
registered (``python -m molod_addon``, scripts), imports build in local processes.
"""

import bpy

from ..core import import_job
from ..core.errors import InputError, SettingError

__all__ = ["ADDON_NAME", "PLACE", "MolodPreferences", "build_scheduler", "build_memory_limit",
           "CLASSES"]

#: The module Blender knows the add-on by: the extension's package
#: (``bl_ext.REPOSITORY.molod``) or, from a checkout, ``molod_addon``.
ADDON_NAME = __package__.removesuffix(".blender").removesuffix(".molod_addon")
#: Where a user finds these settings, as a message about one says after its name.
PLACE = "Preferences > Add-ons > molod"

_MEANING = {None: "Builds in local processes on this machine (no Dask)",
            "local": "Each build starts a Dask LocalCluster on this machine"}


class MolodPreferences(bpy.types.AddonPreferences):
    bl_idname = ADDON_NAME

    dask_scheduler: bpy.props.StringProperty(
        name="Dask scheduler",
        description="Where imports cluster their pages: empty for local processes, 'local' "
                    "for a Dask LocalCluster on this machine, or tcp://HOST:PORT of a "
                    "running dask scheduler (its workers need numpy, fastcluster and "
                    "molod's preprocess folder). The file built is the same")

    memory_limit: bpy.props.StringProperty(
        name="Memory limit",
        description="Build the deposited model of mmCIF files out of core within this much "
                    "memory (for example 4GB), through files beside the cache: for "
                    "structures larger than memory. Empty builds in memory. The file built "
                    "is the same")

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "dask_scheduler")
        try:
            scheduler = import_job.scheduler_argument(self.dask_scheduler)
            layout.label(text=_MEANING.get(scheduler,
                                           f"Builds send their pages to {scheduler}"),
                         icon="INFO")
        except SettingError as error:
            layout.label(text=error.located(PLACE), icon="ERROR")
        layout.prop(self, "memory_limit")
        try:
            limited = import_job.memory_limit_setting(self.memory_limit)
            layout.label(text="Builds in memory" if limited is None else
                         f"mmCIF models build out of core within {limited}", icon="INFO")
        except SettingError as error:
            layout.label(text=error.located(PLACE), icon="ERROR")


def build_scheduler(context):
    """
    The ``--scheduler`` of an import's build: None (local processes), ``"local"`` or
    ``tcp://HOST:PORT``.

    Raises
    ------
    InputError
        The setting is malformed or dask cannot be imported (one line naming the setting
        and where it is).
    """
    addon = context.preferences.addons.get(ADDON_NAME)
    if addon is None:  # registered, not enabled: there are no preferences
        return None
    try:
        return import_job.scheduler_argument(addon.preferences.dask_scheduler)
    except SettingError as error:
        raise InputError(error.located(PLACE)) from None


def build_memory_limit(context, source, parameters):
    """
    The ``--memory-limit`` of an import's build of `source` with `parameters`: None (in
    memory) or the setting (:func:`~..core.import_job.memory_limit_argument`).

    Raises
    ------
    InputError
        The setting is not a memory size (one line naming the setting and where it is).
    """
    addon = context.preferences.addons.get(ADDON_NAME)
    if addon is None:  # registered, not enabled: there are no preferences
        return None
    try:
        return import_job.memory_limit_argument(addon.preferences.memory_limit, source,
                                                parameters)
    except SettingError as error:
        raise InputError(error.located(PLACE)) from None


CLASSES = (MolodPreferences,)
