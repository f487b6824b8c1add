"""Reproductions of the dissertation's studies: ``dgenv reproduce NAME --out DIR``.

Each study writes a markdown report (``report.md``), CSV data and PNG figures to ``DIR`` and
returns a summary dict; the report sets our numbers next to the dissertation's and says where
and why they differ.
"""

from . import (aens_open_loop, chapter_5, mas_sections, section_3_4_5, section_3_pso, section_4_2, section_4_3,
               section_4_4_1, table_4_9)

STUDIES = {
    "section-3-pso": section_3_pso.run,
    "section-3.4.5": section_3_4_5.run,
    "section-4.2": section_4_2.run,
    "section-4.3": section_4_3.run,
    "aens-open-loop": aens_open_loop.run,
    "table-4.9": table_4_9.run,
    "section-4.4.2": mas_sections.run,
    "section-4.4.1": section_4_4_1.run,
    "chapter-5": chapter_5.run,
}
