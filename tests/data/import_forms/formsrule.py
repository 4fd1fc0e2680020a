import dqnlib
from dqnlib.rules import TDRule

dqnlib.register("rule", "import_forms_td", lambda: TDRule())
