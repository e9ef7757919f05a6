"""The base of the errors about an input that cannot be used (docs/api.md, "Errors").

:class:`InputError` names where the input is wrong: the file, the data row, the file line,
the column. Each reader raises a subclass named for what it reads: a survey table
(``usblcal.read.SurveyError``), a ping table (``PingTableError``), a sound-velocity profile
(``ProfileError``), a raw log (``LogError``), a result file (``ResultError``). A caller that
reports any bad input catches this one class.

>>> str(InputError("not a number", path="s.csv", row=2, file_line=4, column="easting"))
"s.csv, row 3 (file line 4), column 'easting': not a number"
>>> str(InputError("line too long", path="log.txt", file_line=7))
'log.txt, line 7: line too long'
"""

from __future__ import annotations

from ._text import printable, quoted

__all__ = ["InputError"]


class InputError(ValueError):
    """An input that cannot be used, with where it is wrong.

    Parameters
    ----------
    message : str
        What is wrong, without the where (it is put in front).
    path : str, optional
        The file (or the source name of data given in memory).
    row : int, optional
        The 0-based data row of a table.
    column : str, optional
        The column (of a table) or the key (of a JSON file).
    file_line : int, optional
        The 1-based line of the file (where ``row`` starts, for a CSV table).

    Attributes
    ----------
    path, row, column, file_line
        As given; text from the file is escaped in the message (:func:`usblcal._text.printable`),
        the attributes keep it as it was.
    """

    def __init__(self, message: str, *, path: str | None = None, row: int | None = None,
                 column: str | None = None, file_line: int | None = None):
        self.path, self.row, self.column, self.file_line = path, row, column, file_line
        where = self._where()
        super().__init__(f"{', '.join(where)}: {message}" if where else message)

    def _where(self) -> list[str]:
        """The parts of the where, in the order they are shown."""
        where = []
        if self.path is not None:
            where.append(printable(self.path, max_chars=300))
        if self.row is not None:
            fl = self.file_line
            where.append(f"row {self.row + 1} (file line {fl})" if fl is not None else f"row {self.row + 1}")
        elif self.file_line is not None:
            where.append(f"line {self.file_line}")
        if self.column is not None:
            where.append(f"column {quoted(self.column)}")
        return where
