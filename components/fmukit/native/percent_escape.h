/* A log text as the format argument of an fmi2CallbackLogger, '%' doubled: it reads the same in
   hosts that format the message and in hosts that print it as it is. Shared by the loader and the
   FMI-to-Python layer; the caller frees the copy (NULL when out of memory). */
#ifndef PERCENT_ESCAPE_H
#define PERCENT_ESCAPE_H

#include <stdlib.h>
#include <string.h>

static char *percent_escaped(const char *text)
{
    char *escaped = malloc(2 * strlen(text) + 1), *out = escaped;
    if (!escaped)
        return NULL;
    for (const char *in = text; *in; in++) {
        if (*in == '%')
            *out++ = '%';
        *out++ = *in;
    }
    *out = '\0';
    return escaped;
}

#endif
