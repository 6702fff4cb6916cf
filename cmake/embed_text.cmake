# Writes OUTPUT: a C++ source defining `const char* SYMBOL` (in NAMESPACE) holding INPUT's text.
file(READ "${INPUT}" text)
file(WRITE "${OUTPUT}.tmp"
"// Generated from ${INPUT} by cmake/embed_text.cmake. Do not edit.\n"
"namespace ${NAMESPACE} {\n"
"extern const char* const ${SYMBOL};\n"
"const char* const ${SYMBOL} = R\"geolift_text(${text})geolift_text\";\n"
"}  // namespace ${NAMESPACE}\n")
file(COPY_FILE "${OUTPUT}.tmp" "${OUTPUT}" ONLY_IF_DIFFERENT)
