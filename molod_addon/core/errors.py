"""
The add-on's errors are those of :mod:`preprocess.errors`, and one kind of its own of their
:class:`InputError`: a ``.lod`` problem found while reading a page reaches the sidebar, the
render report and the command line as the one line the reader wrote, naming the file.

InputError
    A structure file, a parameter or an output path that molod cannot use.
LodFormatError
    A ``.lod`` file that is missing, truncated, corrupt or of another version (an
    :class:`InputError`).
SettingError
    A setting of the add-on whose value cannot work (an :class:`InputError`); the layer
    that shows the setting says where it is.
"""

from ._preprocess import InputError, LodFormatError

__all__ = ["InputError", "LodFormatError", "SettingError"]


class SettingError(InputError):
    """
    A setting's value cannot work. The message starts with the setting's name
    (:attr:`setting`), as molod calls it; where the user finds the setting is for the layer
    that shows it to add (:meth:`located`), so that ``core`` names no menu.

    Parameters
    ----------
    setting : str
        The setting's name, e.g. ``"Memory limit"``.
    message : str
        One line that starts with `setting`: what is wrong, what was expected, what to do.
    """

    def __init__(self, setting, message):
        if not message.startswith(setting):
            raise ValueError(f"a SettingError's message starts with its setting {setting!r}, "
                             f"but got {message!r}")
        super().__init__(message)
        self.setting = setting

    def __reduce__(self):  # (the default would call __init__ with the message alone)
        return type(self), (self.setting, str(self))

    def located(self, place):
        """
        The message with `place` in brackets after the setting's name.

        Examples
        --------
        >>> error = SettingError("Memory limit", "Memory limit: '4XB' is not a memory size")
        >>> error.located("Preferences > Add-ons > molod")
        "Memory limit (Preferences > Add-ons > molod): '4XB' is not a memory size"
        """
        return f"{self.setting} ({place}){str(self)[len(self.setting):]}"
