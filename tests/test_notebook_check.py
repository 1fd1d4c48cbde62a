"""A notebook's check cell names the notebook and its cells, never the temp file it graded."""

from __future__ import annotations

from course_rl import notebooks as nb

HISTORY = ["# [td] given code\nimport numpy as np\n",
           "# [td] exercise: td0_update\ndef td0_update(V, s, r, s_next, done, alpha, gamma):\n    x = (\n"]


def test_report_lines_name_the_cell_and_its_line():
    source = nb.collect_module_source("td", HISTORY)
    folder = "/tmp/course_rl_notebook_abc123"
    report = (f"td  ({folder}/td.py)\n  FAIL  0/3  td: td0_update\n"
              "        td.py has a syntax error at line 6: '(' was never closed: x = (\n"
              "        it was stopped while running td.py line 5, in td0_update\n")
    text = nb._in_notebook_words(report, "td", folder, source)
    assert folder not in text and "/tmp" not in text
    assert "td  (this notebook's code)" in text
    # line 6 of the collected source is line 3 of the exercise cell (its marker comment is line 1)
    assert "the code has a syntax error in the cell 'exercise: td0_update', line 3" in text
    assert "while running the cell 'exercise: td0_update', line 2, in td0_update" in text
