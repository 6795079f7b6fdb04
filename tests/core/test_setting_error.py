"""A setting's error in core states facts and names no menu: its message starts with the
setting's name, and the layer that shows the setting says where it is (the Blender layer:
Preferences > Add-ons > molod, tests/blender/test_import_*.py)."""

import pickle

import pytest

from molod_addon.core.errors import InputError, SettingError
from molod_addon.core.import_job import memory_limit_setting, scheduler_argument


@pytest.mark.parametrize("check, setting, name", [
    (scheduler_argument, "tcp://host", "Dask scheduler"),
    (memory_limit_setting, "4XB", "Memory limit")])
def test_a_bad_setting_is_named_by_core_without_where_it_is(check, setting, name):
    with pytest.raises(SettingError) as raised:
        check(setting)
    error = raised.value
    assert isinstance(error, InputError) and error.setting == name
    assert str(error).startswith(f"{name}: '{setting}' ") and "Preferences" not in str(error)
    assert error.located("Somewhere > molod") == (
        f"{name} (Somewhere > molod): {str(error).removeprefix(f'{name}: ')}")


def test_a_setting_error_keeps_its_setting_through_pickle_and_starts_with_it():
    error = pickle.loads(pickle.dumps(SettingError("Memory limit", "Memory limit: too low")))
    assert (error.setting, str(error)) == ("Memory limit", "Memory limit: too low")
    with pytest.raises(ValueError, match="starts with its setting 'Memory limit'"):
        SettingError("Memory limit", "too low")
