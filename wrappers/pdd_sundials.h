/* Declarations bindgen reads for the parts of SUNDIALS that sundials-sys does not expose:
 * the library's own version query (recorded in every archive's /solver group) and the
 * names SUNDIALS gives its return flags (used in error messages). */
#include <sundials/sundials_version.h>
#include <cvodes/cvodes.h>
#include <idas/idas.h>
