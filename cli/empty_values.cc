// Every option that takes a value refuses an empty one: `--label ''` used to be taken as no
// --label at all, so the command did something else than asked, silently.
#include "cli/context.h"

namespace geolift::cli {
namespace {

const CLI::Validator& NonEmpty() {
  static const CLI::Validator kValidator(
      [](std::string& value) {
        return value.empty() ? std::string("an empty value is not allowed") : std::string();
      },
      "", "NONEMPTY");
  return kValidator;
}

}  // namespace

void RefuseEmptyValues(CLI::App& app) {
  for (CLI::Option* option : app.get_options([](CLI::Option* o) { return o->get_type_size() > 0; }))
    option->check(NonEmpty());
  for (CLI::App* sub : app.get_subcommands([](CLI::App*) { return true; })) RefuseEmptyValues(*sub);
}

}  // namespace geolift::cli
