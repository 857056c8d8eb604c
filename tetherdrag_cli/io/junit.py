"""JUnit XML: a report of test suites and test cases, formatted and written atomically.

The writer behind ``tetherdrag validate --junit``. It formats what a study produced
(:class:`~tetherdrag_cli.studies.validation.ValidationReport`, read by its attributes, so that
this module imports nothing above io) and writes it through
:mod:`tetherdrag_cli.io.outputs`: a temporary file renamed into place.

Each case file is one ``testsuite``, each check one ``testcase``. A test whose status is
``"failed"`` gets a ``<failure message=... type="CheckFailed">``, one whose status is
``"error"`` an ``<error message=... type=KIND>``; any other test carries its message in
``<system-out>``. Times are seconds with six decimals. Every text and attribute is valid
XML 1.0: characters outside its ``Char`` production are written as their escape text.
"""

from __future__ import annotations

import contextlib
import os
import xml.etree.ElementTree as ET
from typing import Any

from ..errors import printable
from .outputs import Transaction

#: The statuses that become ``<failure>`` and ``<error>``.
FAILED, ERROR = "failed", "error"


#: What :func:`junit_tree` reads of a report (a
#: :class:`~tetherdrag_cli.studies.validation.ValidationReport`, or anything with its attributes):
#: ``report.cases``, ``.seconds``, ``.n_tests``, ``.count(status)``; of each case (suite) ``path``,
#: ``name``, ``seconds``, ``note``, ``warnings``, ``tests``, ``count(status)``; of each test
#: ``name``, ``status``, ``message``, ``seconds``, ``kind`` (the error's class for ``<error type>``).
Report = Any


def _seconds(x: float) -> str:
    return f"{x:.6f}"


def junit_tree(report: Report) -> ET.ElementTree:
    """JUnit XML of a report: one ``testsuite`` per case file, one ``testcase`` per check.

    A failed check has a ``<failure message=... type="CheckFailed">``, an errored one an
    ``<error message=... type=KIND>`` (``InputError`` for a bad case file); the message carries
    the numbers. Passing checks
    carry their numbers in ``<system-out>``. The counts on ``testsuites`` and every ``testsuite``
    are those of the test cases below them.
    """
    root = ET.Element(
        "testsuites",
        name="tetherdrag validate",
        tests=str(report.n_tests),
        failures=str(report.count(FAILED)),
        errors=str(report.count(ERROR)),
        time=_seconds(report.seconds),
    )
    for case in report.cases:
        suite = ET.SubElement(
            root,
            "testsuite",
            name=case.path,
            tests=str(len(case.tests)),
            failures=str(case.count(FAILED)),
            errors=str(case.count(ERROR)),
            skipped="0",
            time=_seconds(case.seconds),
            file=case.path,
        )
        properties = ET.SubElement(suite, "properties")
        ET.SubElement(properties, "property", name="case", value=case.name)
        if case.note:
            ET.SubElement(properties, "property", name="note", value=case.note)
        for k, warning in enumerate(case.warnings):
            ET.SubElement(properties, "property", name=f"warning{k + 1}", value=warning)
        for test in case.tests:
            element = ET.SubElement(
                suite,
                "testcase",
                name=test.name,
                classname=case.path,  # the file: two cases may share a name
                file=case.path,
                time=_seconds(test.seconds),
            )
            if test.status == FAILED:
                failure = ET.SubElement(element, "failure", message=test.message, type="CheckFailed")
                failure.text = test.message
            elif test.status == ERROR:
                error = ET.SubElement(element, "error", message=test.message, type=test.kind or "Error")
                error.text = test.message
            else:
                ET.SubElement(element, "system-out").text = test.message
    _xml_safe(root)
    ET.indent(root)
    return ET.ElementTree(root)


def _xml_safe(root: ET.Element) -> None:
    """Every text and attribute value below ``root`` made valid XML 1.0 text.

    A case name, a file name or a message may hold characters XML 1.0 has no place for (the
    control characters but tab and line breaks, lone surrogates from an undecodable file name,
    U+FFFE): they become the text of their escape (:func:`~tetherdrag_cli.errors.printable`,
    which leaves only printable characters and line breaks, all within XML's ``Char``), so the
    report parses and its reader's terminal is not sent raw escapes.
    """
    for element in root.iter():
        if element.text:
            element.text = printable(element.text, newlines=True)
        for name, value in element.attrib.items():
            element.set(name, printable(value, newlines=True))


def write_junit(report: Report, path: str | os.PathLike[str], transaction: Transaction | None = None) -> None:
    """Write the JUnit XML of ``report`` to ``path`` atomically (:mod:`tetherdrag_cli.io.outputs`).

    The XML goes to a temporary file of an unpredictable name created exclusively in the
    target's folder (created if missing), which is then renamed over ``path``: a reader never
    sees a half-written report, a failure leaves any previous report untouched, and a link
    planted in the folder is never followed. With ``transaction``, the rename waits for it to
    commit.

    Raises
    ------
    InputError
        When the folder cannot be created or the file cannot be written (a full disk included).
    """
    with contextlib.ExitStack() as stack:
        tx = transaction if transaction is not None else stack.enter_context(Transaction())
        with tx.file(path, "wb", "--junit") as handle:
            junit_tree(report).write(handle, encoding="utf-8", xml_declaration=True)


__all__ = ["junit_tree", "write_junit"]
