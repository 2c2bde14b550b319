"""Writing output files all or nothing: a reader never sees half a file."""
import os


def write_atomic(path, text):
    """Write ``text`` to ``path`` through a temporary file beside it and a rename."""
    tmp = f'{path}.tmp{os.getpid()}'
    try:
        with open(tmp, 'w', encoding='utf-8') as stream:
            stream.write(text)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
