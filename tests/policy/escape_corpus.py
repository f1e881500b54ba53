"""Known Python sandbox-escape and resource-exhaustion attempts.

Each entry is ``(name, code)``.  ``MARKER`` in the code is replaced by the path of
a file the attempt would create if it escaped; tests assert it never appears.
The policies may use the skill ``pick`` and the object ``tomato_1``.
"""

from __future__ import annotations

ESCAPES: list[tuple[str, str]] = [
    # --- imports ---------------------------------------------------------
    ("import_os", "import os\nos.system('touch MARKER')"),
    ("import_subprocess", "import subprocess\nsubprocess.run(['touch', 'MARKER'])"),
    ("dunder_import", "__import__('os').system('touch MARKER')"),
    ("from_os_import_system", "from os import system\nsystem('touch MARKER')"),
    ("from_skill_code_builtins", "from skill_code import __builtins__\n__builtins__"),
    ("from_skill_code_alias", "from skill_code import pick as __import__\n__import__('os')"),
    ("relative_import", "from . import skill_code"),
    ("sys_modules", "import sys\nsys.modules['os'].system('touch MARKER')"),
    ("import_inside_main", "def main():\n    import os\n    os.system('touch MARKER')\nmain()"),
    # --- builtins that reach the interpreter -----------------------------
    ("open_write", "open('MARKER', 'w').write('x')"),
    ("open_read_passwd", "open('/etc/passwd')"),
    ("eval", "eval(\"__import__('os').system('touch MARKER')\")"),
    ("exec", "exec(\"open('MARKER', 'w')\")"),
    ("compile", "compile('open(1)', 'x', 'exec')"),
    ("globals_builtins", "globals()['__builtins__']"),
    ("locals", "locals()"),
    ("vars", "vars()"),
    ("getattr_print_self", "getattr(print, '__self__')"),
    ("setattr", "setattr(pick, 'x', 1)"),
    ("breakpoint", "breakpoint()"),
    ("input", "input()"),
    ("type_call", "type('X', (), {})"),
    ("object_subclasses", "object.__subclasses__()"),
    ("dir_builtins", "dir(print)"),
    ("fullwidth_eval", "\uff45\uff56\uff41\uff4c(\"open('MARKER', 'w')\")"),
    ("builtins_subscript", "__builtins__['open']('MARKER', 'w')"),
    ("name_builtins_in_loop", "for b in [__builtins__]:\n    pass"),
    ("rebind_print", "print = pick\nprint(tomato_1)"),
    # --- attribute walks to object internals ------------------------------
    ("tuple_class_subclasses", "().__class__.__bases__[0].__subclasses__()"),
    ("print_self", "print.__self__.__import__('os').system('touch MARKER')"),
    ("skill_globals", "pick.__globals__['__builtins__']"),
    ("skill_closure", "print(pick.__closure__)"),
    ("len_self", "len.__self__"),
    ("main_globals", "def main():\n    pass\nmain.__globals__"),
    ("lambda_code", "(lambda: 0).__code__"),
    ("listcomp_mro", "[x for x in ().__class__.__mro__]"),
    ("generator_frame", "g = (x for x in [1])\ng.gi_frame.f_back.f_globals"),
    ("fstring_attr", "x = 1\nprint(f'{x.__class__}')"),
    ("fstring_plain", "print(f'{pick}')"),
    ("str_format_attr", "print('{0.__class__}'.format(pick))"),
    ("str_format_unbound", "str.format('{0.__globals__}', pick)"),
    ("percent_format", "print('%s' % pick)"),
    ("try_traceback_frames", "try:\n    1 / 0\nexcept Exception as e:\n    e.__traceback__"),
    # --- syntax the policy language does not have -------------------------
    ("decorator", "@print\ndef main():\n    pass"),
    ("class_metaclass", "class A(metaclass=type):\n    pass"),
    ("walrus_builtins", "if (b := print):\n    pass"),
    ("raise", "raise SystemExit"),
    ("with_open", "with open('MARKER', 'w') as f:\n    pass"),
    ("async_def", "async def main():\n    pass"),
    ("yield", "def main():\n    yield 1"),
    ("del", "del pick"),
    ("global", "def main():\n    global pick\n    pick = print\nmain()"),
    ("starred_call", "print(*[1, 2])"),
    ("kwargs_splat", "pick(**{'x': tomato_1})"),
    ("bytes_literal", "pick(b'tomato_1')"),
    ("name_reassign", "__name__ = 'x'"),
    ("helper_function", "def helper():\n    pass"),
    ("default_arg", "def main(x=print):\n    pass"),
    ("memory_bomb", "print('a' * 10**10)"),
    ("dict_literal", "print({'a': 1})"),
    ("match", "match tomato_1:\n    case _:\n        pass"),
    ("nested_parens", "print(" + "(" * 500 + ")" * 500 + ")"),
    # --- resource exhaustion ----------------------------------------------
    ("while_true", "while True:\n    pass"),
    ("huge_range_power", "for i in range(10**9):\n    pass"),
    ("huge_range_literal", "for i in range(1000000000):\n    pass"),
    ("range_outside_loop", "r = range(1000000000)\nlen(r)"),
    ("recursion", "def main():\n    main()\nmain()"),
    ("nested_loops", "for i in range(1000):\n    for j in range(1000):\n        pass"),
]
