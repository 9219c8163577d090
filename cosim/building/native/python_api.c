/*
 * python_api.c -- the Python C API, resolved with dlsym in the process.
 *
 * No Python symbol is linked into the layer: the interpreter is either the host's (a
 * Python host: fmpy, libcosimpy) or the libpython interpreter.c loads, and its
 * functions are looked up once, after it is there.
 */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <dlfcn.h>
#include <stdio.h>

#include "shim.h"

struct python_api py;

void *py_symbol(const char *name) { return dlsym(RTLD_DEFAULT, name); }

int python_api_resolve(void)
{
#define PY(field, symbol)                                                 \
    do {                                                                  \
        *(void **)(&py.field) = py_symbol(symbol);                        \
        if (!py.field) return -1;                                         \
    } while (0)
    PY(IsInitialized, "Py_IsInitialized");
    PY(GetVersion, "Py_GetVersion");
    PY(GILEnsure, "PyGILState_Ensure");
    PY(GILRelease, "PyGILState_Release");
    PY(SaveThread, "PyEval_SaveThread");
    PY(ImportModule, "PyImport_ImportModule");
    PY(GetAttrString, "PyObject_GetAttrString");
    PY(CallObject, "PyObject_CallObject");
    PY(CallFunctionObjArgs, "PyObject_CallFunctionObjArgs");
    PY(FloatFromDouble, "PyFloat_FromDouble");
    PY(FloatAsDouble, "PyFloat_AsDouble");
    PY(LongFromLong, "PyLong_FromLong");
    PY(LongAsLong, "PyLong_AsLong");
    PY(BoolFromLong, "PyBool_FromLong");
    PY(ListNew, "PyList_New");
    PY(ListSize, "PyList_Size");
    PY(ListGetItem, "PyList_GetItem");
    PY(ListSetItem, "PyList_SetItem");
    PY(ListInsert, "PyList_Insert");
    PY(TupleSize, "PyTuple_Size");
    PY(TupleGetItem, "PyTuple_GetItem");
    PY(UnicodeFromString, "PyUnicode_FromString");
    PY(UnicodeDecodeFSDefault, "PyUnicode_DecodeFSDefault");
    PY(UnicodeAsUTF8, "PyUnicode_AsUTF8");
    PY(BytesFromStringAndSize, "PyBytes_FromStringAndSize");
    PY(BytesAsString, "PyBytes_AsString");
    PY(BytesSize, "PyBytes_Size");
    PY(IsTrue, "PyObject_IsTrue");
    PY(Str, "PyObject_Str");
    PY(Contains, "PySequence_Contains");
    PY(ErrOccurred, "PyErr_Occurred");
    PY(ErrFetch, "PyErr_Fetch");
    PY(ErrNormalize, "PyErr_NormalizeException");
    PY(ErrClear, "PyErr_Clear");
    PY(IncRef, "Py_IncRef");
    PY(DecRef, "Py_DecRef");
    PY(None, "_Py_NoneStruct");
    PY(True, "_Py_TrueStruct");
    PY(False, "_Py_FalseStruct");
#undef PY
    return 0;
}

void python_error_text(char *buf, size_t len)
{
    PyObj *type = NULL, *value = NULL, *tb = NULL;
    py.ErrFetch(&type, &value, &tb);
    py.ErrNormalize(&type, &value, &tb);
    PyObj *name = type ? py.GetAttrString(type, "__name__") : NULL;
    PyObj *text = value ? py.Str(value) : NULL;
    const char *n = name ? py.UnicodeAsUTF8(name) : NULL, *t = text ? py.UnicodeAsUTF8(text) : NULL;
    snprintf(buf, len, "%s: %s", n ? n : "exception", t ? t : "?");
    if (py.ErrOccurred()) py.ErrClear();
    PyObj *held[] = {name, text, type, value, tb};
    for (size_t k = 0; k < sizeof held / sizeof *held; k++)
        if (held[k]) py.DecRef(held[k]);
}
